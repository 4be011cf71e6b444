"""Sharded, resumable generation of the minimum-jerk OCP data set, and its loading.

Layout of a data set directory::

    dataset.json            domain, OCP configuration, base seed, shard size (written once)
    shard_000000.npz        one file per shard, written to a temporary name and renamed
    ...

Each shard holds ``q`` (n, 8), ``states`` (n, N + 1, 5), ``controls`` (n, N, 2), ``status`` (n,)
(:data:`riskplan.primitives.ocp.STATUS_OK` = 0 for a kept solve), ``solver`` (n,) (0 fatrop,
1 ipopt), ``iterations`` (n,), ``seed`` (the shard's entropy), ``xcheck_q`` / ``xcheck_err``
(IPOPT re-solves of a random subset and their largest state difference to fatrop) and timing.
On resume every existing shard is verified (:func:`verify_shard`: it loads, has every key, stores
the index of its name and that index's seed, consistent sizes); a bad one and stray temporary
files are reported and recomputed. The folder is locked (``.generate.lock``) while a run writes it.
The shard seed is ``numpy.random.SeedSequence([base_seed, shard_index])``, so shard ``i`` is the
same whoever computes it (up to floating-point rounding: numpy's SIMD functions may differ by one
ulp with memory alignment) and a re-run only computes the shards that are missing.

Shards run on a local :class:`concurrent.futures.ProcessPoolExecutor` by default or, given an
address, as Ray tasks on a cluster (``ray.init(address=...)``); the driver writes the files.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from riskplan.primitives.domain import DEFAULT_DOMAIN, Domain, mirror
from riskplan.primitives.ocp import STATUS_OK, OCPConfig

SOLVERS = ("fatrop", "ipopt")
META_NAME = "dataset.json"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class ShardSpec:
    """Everything a worker needs to compute one shard (picklable).

    Attributes
    ----------
    index : int
        Shard index.
    size : int
        Number of boundary conditions sampled in the shard.
    base_seed : int
        Base seed of the data set.
    xcheck_fraction : float
        Share of the shard's problems re-solved with IPOPT as a cross-check [-].
    fallback : bool
        Re-solve fatrop failures with IPOPT.
    domain : dict
        :meth:`Domain.to_dict`.
    ocp : dict
        OCP configuration (:class:`OCPConfig` fields, vehicle as a dict).
    jit : bool
        Evaluate the NLP with compiled machine code (:func:`riskplan.primitives.ocp.solve_min_jerk`);
        the same problems and solver, so not part of the data set's identity.
    """

    index: int
    size: int
    base_seed: int
    xcheck_fraction: float
    fallback: bool
    domain: dict
    ocp: dict
    jit: bool = False


def _ocp_from_dict(d: dict) -> OCPConfig:
    from riskplan.vehicle.params import VehicleParams

    d = dict(d)
    d["vehicle"] = VehicleParams(**d["vehicle"])
    return OCPConfig(**d)


def shard_seed(base_seed: int, index: int) -> np.random.SeedSequence:
    """Deterministic seed of shard ``index``."""
    return np.random.SeedSequence([int(base_seed), int(index)])


def compute_shard(spec: ShardSpec) -> dict:
    """Sample and solve one shard; returns the arrays to store (see the module docstring)."""
    from riskplan.primitives.ocp import STATUS_RECHECK_FAILED, recheck, solve_min_jerk

    t0 = time.perf_counter()
    c0 = time.process_time()
    domain = Domain.from_dict(spec.domain)
    cfg = _ocp_from_dict(spec.ocp)
    ss = shard_seed(spec.base_seed, spec.index)
    rng = np.random.default_rng(ss)
    q = domain.sample(spec.size, rng)
    n, N = len(q), cfg.n_steps
    states = np.full((n, N + 1, 5), np.nan)
    controls = np.full((n, N, 2), np.nan)
    status = np.zeros(n, np.int8)
    solver = np.zeros(n, np.int8)
    iters = np.zeros(n, np.int16)
    xcheck = rng.uniform(size=n) < spec.xcheck_fraction
    xq, xerr = [], []
    for i in range(n):
        r = solve_min_jerk(q[i], "fatrop", cfg, check=False, jit=spec.jit)
        if not r.ok and spec.fallback:
            r2 = solve_min_jerk(q[i], "ipopt", cfg, check=False)  # rare: not worth a compilation
            if r2.ok:
                r = r2
        states[i], controls[i] = r.states, r.controls
        status[i], solver[i], iters[i] = r.status, SOLVERS.index(r.solver), r.iterations
        if xcheck[i] and r.ok:
            r2 = solve_min_jerk(q[i], "ipopt", cfg, check=False)
            xq.append(i)
            xerr.append(np.abs(r2.states - r.states).max() if r2.ok else np.inf)
    # batched re-check (sampled queries are in the ego frame, so par = q[:, 3:])
    cand = status == STATUS_OK
    if cand.any():
        ok, sim = recheck(q[cand, 3:], states[cand], controls[cand], cfg)
        idx = np.flatnonzero(cand)
        states[idx] = sim
        status[idx[~ok]] = STATUS_RECHECK_FAILED
    return dict(q=q, states=states, controls=controls, status=status, solver=solver,
                iterations=iters, seed=np.array(ss.entropy, dtype=object).astype(str),
                index=np.int64(spec.index), xcheck_idx=np.array(xq, dtype=np.int64),
                xcheck_err=np.array(xerr, dtype=float), wall_s=np.float64(time.perf_counter() - t0),
                cpu_s=np.float64(time.process_time() - c0))


def shard_path(out: Path, index: int) -> Path:
    return Path(out) / f"shard_{index:06d}.npz"


def write_shard(out: Path, index: int, arrays: dict) -> Path:
    """Write a shard atomically (temporary name, fsync, rename)."""
    final = shard_path(out, index)
    tmp = final.with_name(f".{final.stem}.{os.getpid()}.tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, final)
    return final


def _meta(domain: Domain, cfg: OCPConfig, base_seed: int, shard_size: int,
          xcheck_fraction: float, fallback: bool) -> dict:
    return dict(format=FORMAT_VERSION, domain=domain.to_dict(), ocp=asdict(cfg), base_seed=int(base_seed),
                shard_size=int(shard_size), xcheck_fraction=float(xcheck_fraction), fallback=bool(fallback))


def prepare(out: Path, domain: Domain, cfg: OCPConfig, base_seed: int, shard_size: int,
            xcheck_fraction: float, fallback: bool) -> dict:
    """Create ``out`` with its ``dataset.json`` or check that an existing one matches."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = _meta(domain, cfg, base_seed, shard_size, xcheck_fraction, fallback)
    path = out / META_NAME
    if path.exists():
        old = json.loads(path.read_text())
        if old != json.loads(json.dumps(meta)):
            raise ValueError(f"{path} was written with other settings; use another --out or the same "
                             "settings (seed, shard size, domain, OCP)")
    else:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(meta, indent=2))
        os.replace(tmp, path)
    return meta


def missing_shards(out: Path, n_shards: int) -> list[int]:
    """Indices in ``range(n_shards)`` without a finished shard file (existence only; see :func:`bad_shards`)."""
    return [i for i in range(n_shards) if not shard_path(out, i).exists()]


class DatasetError(ValueError):
    """A data set that cannot be used (corrupt or misplaced shard); the message is one line."""


SHARD_KEYS = ("q", "states", "controls", "status", "solver", "iterations", "seed", "index", "xcheck_idx",
              "xcheck_err", "wall_s", "cpu_s")


def verify_shard(path: str | Path, index: int, meta: dict) -> str | None:
    """Why the shard file ``path`` is not a valid shard ``index`` of the data set ``meta``, or None.

    Checks that it loads (a truncated or 0-byte file does not), has every key of
    :data:`SHARD_KEYS`, stores the index of its name (a shard copied under another name does not)
    and the seed of that index, and that its arrays have consistent sizes: ``q`` (n, 8),
    ``states`` (n, N + 1, 5), ``controls`` (n, N, 2), ``status`` / ``solver`` / ``iterations`` (n,)
    with ``n`` the data set's shard size and ``N`` its OCP's steps.
    """
    arrays, why = _read_shard(path)
    return why if arrays is None else _check_arrays(arrays, index, meta)


def _read_shard(path: str | Path) -> tuple[dict | None, str | None]:
    """Every array of :data:`SHARD_KEYS` from a shard file, or (None, why it cannot be read)."""
    import zipfile

    try:
        with np.load(Path(path), allow_pickle=False) as z:
            missing = [k for k in SHARD_KEYS if k not in z.files]
            if missing:
                return None, f"lacks {', '.join(missing)}"
            return {k: z[k] for k in SHARD_KEYS}, None
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, KeyError) as exc:
        return None, f"unreadable ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'truncated'})"


def _check_arrays(arrays: dict, index: int, meta: dict) -> str | None:
    stored = int(arrays["index"])
    if stored != index:
        return f"stores shard index {stored} (a copy of shard {stored}?)"
    if list(arrays["seed"].astype(str)) != [str(e) for e in np.atleast_1d(
            shard_seed(meta["base_seed"], index).entropy)]:
        return "its seed is not the seed of its index"
    n = int(meta["shard_size"])
    steps = int(round(meta["ocp"]["horizon"] / meta["ocp"]["dt"])) if "horizon" in meta.get("ocp", {}) else None
    want = {"q": (n, 8), "status": (n,), "solver": (n,), "iterations": (n,)}
    if steps is not None:
        want.update(states=(n, steps + 1, 5), controls=(n, steps, 2))
    for k, shape in want.items():
        if arrays[k].shape != shape:
            return f"{k} has shape {arrays[k].shape}, expected {shape}"
    if len(arrays["xcheck_idx"]) != len(arrays["xcheck_err"]):
        return "xcheck_idx and xcheck_err differ in length"
    return None


def stray_temporaries(out: Path) -> list[Path]:
    """Temporary shard files left by a killed run (``.shard_*.tmp.npz``)."""
    return sorted(Path(out).glob(".shard_*.tmp.npz"))


def bad_shards(out: Path, n_shards: int, meta: dict) -> dict[int, str]:
    """Existing shard files in ``range(n_shards)`` that fail :func:`verify_shard`, with the reason."""
    bad = {}
    for i in range(n_shards):
        p = shard_path(out, i)
        if p.exists():
            why = verify_shard(p, i, meta)
            if why is not None:
                bad[i] = why
    return bad


def _local_map(fn: Callable, specs: list, workers: int) -> Iterator:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if workers <= 1:
        for s in specs:
            yield fn(s)
        return
    from riskplan.runtime import die_with_parent

    ctx = mp.get_context("spawn")
    # workers exit when this process dies (kill -9 included) instead of finishing their shard as orphans
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=die_with_parent,
                             initargs=(os.getpid(),)) as ex:
        futures = [ex.submit(fn, s) for s in specs]
        try:
            for f in as_completed(futures):
                yield f.result()
        finally:
            for f in futures:
                f.cancel()


def _ray_map(fn: Callable, specs: list, address: str, max_in_flight: int) -> Iterator:
    import ray

    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, ignore_reinit_error=True,
                 log_to_driver=False)
    remote = ray.remote(fn)
    pending, queue = [], list(specs)
    while queue or pending:
        while queue and len(pending) < max_in_flight:
            pending.append(remote.remote(queue.pop(0)))
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


def generate(out: str | Path, count: int, workers: int = 2, shard_size: int = 2000, base_seed: int = 0,
             ray_address: str | None = None, domain: Domain = DEFAULT_DOMAIN, cfg: OCPConfig | None = None,
             xcheck_fraction: float = 0.01, fallback: bool = False, progress: bool = True,
             log: Callable[[str], None] | None = None, jit: bool = False) -> dict:
    """Generate (or complete) a data set of ``count`` sampled boundary conditions.

    Parameters
    ----------
    out : directory of the data set (created; an existing one is resumed)
    count : number of boundary conditions to sample (rounded up to whole shards); the number of
        kept (converged and re-checked) solutions is reported
    workers : local worker processes (ignored with ``ray_address``)
    shard_size : problems per shard (a killed run loses at most the shards in flight)
    base_seed : base seed; shard ``i`` uses ``SeedSequence([base_seed, i])``
    ray_address : Ray cluster address (``"auto"``, ``"ray://host:10001"``, or ``"local"`` for a
        fresh local Ray instance); None uses a local process pool
    xcheck_fraction : share of solves re-solved with IPOPT as a cross-check
    fallback : re-solve fatrop failures with IPOPT
    jit : compile the fatrop NLP's functions to machine code in every worker (about 10 s once per
        worker process, then 1.6x faster solves; needs a C compiler); the data are the same
        problems and solver (the rare IPOPT re-solves stay in casadi's virtual machine)

    Returns
    -------
    dict with the run's shards, solves, kept solves, wall time and solves/s
    """
    cfg = cfg or OCPConfig()
    if count <= 0 or shard_size <= 0 or workers <= 0:
        raise ValueError("count, shard_size and workers must be positive")
    from riskplan.runtime import DirLock, writable_dir

    out = writable_dir(out, "data set folder")
    lock = DirLock(out, ".generate.lock", "data set folder").acquire()  # one generate per folder
    try:
        return _generate_locked(out, count, workers, shard_size, base_seed, ray_address, domain, cfg,
                                xcheck_fraction, fallback, progress, log, jit)
    finally:
        lock.release()


def _note(msg: str, log: Callable[[str], None] | None) -> None:
    import sys

    if log is not None:
        log(msg)
    else:
        print(f"riskplan dataset: note: {msg}", file=sys.stderr, flush=True)


def _generate_locked(out: Path, count, workers, shard_size, base_seed, ray_address, domain, cfg,
                     xcheck_fraction, fallback, progress, log, jit=False) -> dict:
    meta = prepare(out, domain, cfg, base_seed, shard_size, xcheck_fraction, fallback)
    meta = json.loads(json.dumps(meta))
    n_shards = -(-int(count) // int(shard_size))
    for tmp in stray_temporaries(out):  # the folder is locked: nobody else is writing them
        tmp.unlink(missing_ok=True)
        _note(f"removed {tmp.name}, a partial shard left by an interrupted run", log)
    for i, why in bad_shards(out, n_shards, meta).items():
        shard_path(out, i).unlink()
        _note(f"{shard_path(out, i).name} is not a valid shard ({why}); recomputing it", log)
    todo = missing_shards(out, n_shards)
    specs = [ShardSpec(i, shard_size, base_seed, xcheck_fraction, fallback, meta["domain"], meta["ocp"], bool(jit))
             for i in todo]
    t0 = time.perf_counter()
    solves = kept = 0
    bar = None
    if progress:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=len(specs) * shard_size, unit="solve", smoothing=0.05, dynamic_ncols=True,
                   mininterval=1.0 if sys.stderr.isatty() else 30.0,
                   desc=f"{n_shards - len(todo)}/{n_shards} shards done")
    it = (_ray_map(compute_shard, specs, ray_address, max_in_flight=max(2, 2 * workers))
          if ray_address else _local_map(compute_shard, specs, workers))
    done = 0
    for arrays in it:
        write_shard(out, int(arrays["index"]), arrays)
        done += 1
        solves += len(arrays["status"])
        kept += int((arrays["status"] == STATUS_OK).sum())
        el = time.perf_counter() - t0
        if bar is not None:
            bar.set_description(f"{n_shards - len(todo) + done}/{n_shards} shards done")
            bar.set_postfix(solves_s=f"{solves / el:.1f}", success=f"{kept / max(solves, 1):.3f}")
            bar.update(len(arrays["status"]))
        if log is not None:
            log(f"shard {int(arrays['index'])}: {len(arrays['status'])} solves, "
                f"{int((arrays['status'] == STATUS_OK).sum())} kept, {float(arrays['wall_s']):.1f} s")
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    return dict(shards_total=n_shards, shards_run=len(specs), solves=solves, kept=kept, wall_s=wall,
                solves_per_s=solves / wall if wall > 0 else 0.0)


def shard_files(data: str | Path) -> list[Path]:
    """Finished shard files of a data set, sorted by index."""
    return sorted(Path(data).glob("shard_[0-9][0-9][0-9][0-9][0-9][0-9].npz"))


def load_meta(data: str | Path) -> dict:
    path = Path(data) / META_NAME
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: not a data set directory")
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path} is not a data set description ({type(exc).__name__})") from None


@dataclass
class Dataset:
    """Kept solutions of a data set (converged and re-checked).

    Attributes
    ----------
    q : ndarray (M, 8); states : ndarray (M, N + 1, 5); controls : ndarray (M, N, 2)
    shard : ndarray (M,) shard index of each solution
    meta : dict (dataset.json)
    stats : dict (solves, kept, wall and CPU seconds summed over shards, cross-check errors)
    sha256 : str  hash over the kept q and states (identifies the training data)
    """

    q: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    shard: np.ndarray
    meta: dict
    stats: dict
    sha256: str

    def __len__(self) -> int:
        return len(self.q)


def load_dataset(data: str | Path, max_shards: int | None = None, dtype=np.float64) -> Dataset:
    """Load the kept solutions of every finished shard (failed solves are dropped here)."""
    meta = load_meta(data)
    files = shard_files(data)
    if max_shards is not None:
        files = files[:max_shards]
    qs, sts, cts, sh = [], [], [], []
    solves = kept = 0
    wall = cpu = 0.0
    xerr = []
    h = hashlib.sha256()
    for f in files:
        z, why = _read_shard(f)
        if z is not None:
            why = _check_arrays(z, int(f.stem.split("_")[1]), meta)
        if why is not None:  # a corrupt or misplaced shard: one line, not a BadZipFile / EOFError traceback
            raise DatasetError(f"{f} is not a valid shard ({why}); run `riskplan dataset generate` with the "
                               "same settings again to recompute it, or delete it")
        ok = z["status"] == STATUS_OK
        solves += len(ok)
        kept += int(ok.sum())
        wall += float(z["wall_s"])
        cpu += float(z["cpu_s"])
        xerr.append(z["xcheck_err"])
        q, st = z["q"][ok], z["states"][ok]
        h.update(np.ascontiguousarray(q).tobytes())
        h.update(np.ascontiguousarray(st).tobytes())
        qs.append(q)
        sts.append(st.astype(dtype))
        cts.append(z["controls"][ok].astype(dtype))
        sh.append(np.full(int(ok.sum()), int(z["index"])))
    if not files:
        raise FileNotFoundError(f"no shard files in {data}")
    xe = np.concatenate(xerr) if xerr else np.zeros(0)
    stats = dict(shards=len(files), solves=solves, kept=kept, shard_wall_s=wall, shard_cpu_s=cpu,
                 xcheck_n=int(len(xe)), xcheck_max=float(xe.max()) if len(xe) else None,
                 xcheck_p99=float(np.percentile(xe, 99)) if len(xe) else None)
    return Dataset(np.concatenate(qs), np.concatenate(sts), np.concatenate(cts), np.concatenate(sh),
                   meta, stats, h.hexdigest())


def with_mirror(q: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Append the mirror images (negate y, theta, delta) of (q, states): (2M, 8), (2M, N + 1, 5)."""
    mq, ms, _ = mirror(q, states)
    return np.concatenate([q, mq]), np.concatenate([states, ms])
