"""``riskplan bench``: plan the jobs, skip the finished ones, run the rest on a pool, append rows."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import socket
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from riskplan.bench.execute import failure_row, run_group, run_job
from riskplan.bench.jobs import discover_scenarios, group_jobs, make_jobs
from riskplan.bench.pool import TaskKilled, make_pool
from riskplan.bench.table import HARNESS_OUTCOMES, ResultsTable

FAILURES = ("invalid", "error", "timeout")


@dataclass(frozen=True)
class BenchConfig:
    """A benchmark run (the resolved form is written to ``DIR/config.json``).

    Attributes
    ----------
    scenarios : folder of CommonRoad XML files
    out : results folder (results.csv, config.json)
    planners : planner names
    list_file : optional file naming the scenario files to use
    predictor : predictor name
    workers : local worker processes (0 = in this process; None = one per CPU)
    ray_address : run on Ray instead (``local`` starts a local Ray; else ray.init(address=...))
    replan_every : replanning period for every planner [steps]; None = 1 (every step) for every
        planner, Frenetix included (its native period 3 is ``replan_every=3``)
    timeout_s : per-job wall-clock limit [s]
    limit : use only the first ``limit`` scenario files
    check_feasibility : drivability-checker feasibility of every driven trajectory
    horizon_steps : prediction horizon [steps] (30 = 3 s)
    retry_errors : run again the jobs whose rows say error or timeout (their old rows are dropped)
    kill_grace_s : a job still running this long past ``timeout_s`` (native code ignoring the limit) is
        killed with its worker process [s]
    progress : show a tqdm progress bar on stderr
    settings : configuration document (YAML text, :mod:`riskplan.config_io`; "" = every default)
    official : run CommonRoad's solution checker (valid_solution) and the benchmark cost on every run
    solutions : write a CommonRoad solution file per run into ``out/solutions/<planner>/``
    cost_function : CommonRoad benchmark cost function id of the solutions and the cost column
    start_method : how local worker processes start ("spawn"; "fork" shares the parent's
        registered planners but deadlocked in multi-threaded C++ of the route planner)
    """

    scenarios: str
    out: str
    planners: tuple[str, ...]
    list_file: str | None = None
    predictor: str = "ground-truth"
    workers: int | None = None
    ray_address: str | None = None
    replan_every: int | None = None
    timeout_s: float = 600.0
    limit: int | None = None
    check_feasibility: bool = True
    horizon_steps: int = 30
    retry_errors: bool = False
    kill_grace_s: float = 30.0
    progress: bool = True
    start_method: str = "spawn"
    settings: str = ""
    official: bool = True
    solutions: bool = False
    cost_function: str = "WX1"

    def __post_init__(self) -> None:
        if not self.planners:
            raise ValueError("no planners given")
        if self.replan_every is not None and self.replan_every < 1:
            raise ValueError(f"the replanning period must be >= 1 step, got {self.replan_every}")
        if self.timeout_s < 0:
            raise ValueError(f"timeout must be >= 0 s, got {self.timeout_s}")


@dataclass
class BenchSummary:
    """What a run did: job counts, outcomes of the jobs it ran, wall time and throughput."""

    total: int
    skipped: int
    ran: int = 0
    failures: int = 0
    outcomes: Counter = field(default_factory=Counter)
    wall_s: float = 0.0
    table: str = ""

    @property
    def jobs_per_hour(self) -> float:
        return 3600.0 * self.ran / self.wall_s if self.wall_s > 0 else float("nan")


def _config_dict(obj) -> object:
    if dataclasses.is_dataclass(obj):
        return {f.name: _config_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    if isinstance(obj, (list, tuple)):
        return [_config_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): _config_dict(v) for k, v in obj.items()}
    return repr(obj)


def resolve_planner(name: str, config: BenchConfig) -> dict:
    """The planner's resolved settings: replanning period, configuration and its hash.

    Builds the planner once here to read its ``config`` (and record its own ``replan_every``); a planner that cannot
    be built here still gets jobs (each becomes an error row with the reason).
    """
    from riskplan.config_io import load_settings_text
    from riskplan.planning import build_planner

    settings = load_settings_text(config.settings)
    note = ""
    try:
        planner = settings.build_planner(name) if config.settings else build_planner(name)
    except Exception as exc:
        planner, note = None, f"could not be built: {type(exc).__name__}: {exc}"
    own = getattr(planner, "replan_every", None)
    per = (settings.doc.get("replan_every") or {}).get(name) or (settings.doc.get("sim") or {}).get("replan_every")
    replan = config.replan_every or (int(per) if per else None) or 1  # one period for all planners (own: recorded)
    resolved = {"planner": name, "replan_every": replan, "planner_default_replan_every": own,
                "planner_config": _config_dict(getattr(planner, "config", None)), "predictor": config.predictor,
                "horizon_steps": config.horizon_steps, "check_feasibility": config.check_feasibility}
    digest = hashlib.sha256(json.dumps(resolved, sort_keys=True).encode()).hexdigest()[:12]
    resolved["config_hash"] = digest
    if note:
        resolved["note"] = note
    return resolved


def _write_config(out: Path, entry: dict) -> None:
    """Append ``entry`` to ``DIR/config.json`` atomically (called with the folder's lock held)."""
    path = out / "config.json"
    doc = {"runs": []}
    if path.is_file():
        try:
            doc = json.loads(path.read_text())
            doc.setdefault("runs", [])
        except (json.JSONDecodeError, AttributeError, UnicodeDecodeError):
            path.replace(out / "config.json.bad")
            _note(f"{path} was unreadable; kept as config.json.bad, a new one started")
            doc = {"runs": []}
    doc["runs"].append(entry)
    tmp = out / f".config.json.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        fh.write(json.dumps(doc, indent=2, sort_keys=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _note(msg: str) -> None:
    """One line on stderr about something the run repaired or took over."""
    print(f"riskplan bench: note: {msg}", file=sys.stderr, flush=True)


LOCK_NAME = ".bench.lock"


def run_bench(config: BenchConfig) -> BenchSummary:
    """Run the jobs of ``config`` that the results table does not have yet.

    Raises
    ------
    ValueError for bad input (missing folder or list, unknown planner or predictor).
    """
    from riskplan.planning import planner_names
    from riskplan.scenario.prediction import build_predictor

    build_predictor(config.predictor)  # unknown name: ValueError before anything runs
    known = planner_names()
    unknown = [p for p in config.planners if p not in known]
    if unknown:
        raise ValueError(f"unknown planner {', '.join(map(repr, unknown))}; choose from {', '.join(known)}")
    files = discover_scenarios(config.scenarios, config.list_file, config.limit)
    from riskplan.runtime import DirLock, writable_dir

    out = writable_dir(config.out, "results folder")  # read-only, /proc, a file: one line, before any work
    lock = DirLock(out, LOCK_NAME, "results folder").acquire()  # a second bench on it is refused
    try:
        return _run_locked(config, files, out, lock)
    finally:
        lock.release()


def _run_locked(config: BenchConfig, files: list, out: Path, lock) -> BenchSummary:
    from riskplan import __version__

    if lock.stale_pid is not None:
        _note(f"took over the lock of an earlier run (pid {lock.stale_pid}) that ended without releasing it")
    table = ResultsTable(out)
    dropped = table.repair()  # refuses a foreign or binary results.csv untouched (TableError)
    if dropped:
        _note(f"dropped the partial last row of {table.path} ({dropped} bytes, left by an interrupted run); "
              "its job runs again")

    resolved = {p: resolve_planner(p, config) for p in dict.fromkeys(config.planners)}
    jobs = make_jobs(files, list(resolved), {p: r["replan_every"] for p, r in resolved.items()}, config.predictor,
                     config.timeout_s, config.check_feasibility, config.horizon_steps,
                     {p: r["config_hash"] for p, r in resolved.items()})
    if config.settings or config.solutions or not config.official or config.cost_function != "WX1":
        import dataclasses as _dc

        jobs = [_dc.replace(j, settings=config.settings, official=config.official, cost_function=config.cost_function,
                            solution_dir=str(out / "solutions" / j.planner) if config.solutions else "")
                for j in jobs]
    keys = {j.key for j in jobs}
    if config.retry_errors:
        stale = {k for k, row in table.finished().items() if k in keys and row["outcome"] in HARNESS_OUTCOMES}
        table.drop(stale)
    finished = table.finished()
    todo = [j for j in jobs if j.key not in finished]
    summary = BenchSummary(total=len(jobs), skipped=len(jobs) - len(todo), table=str(table.path))

    # backstop past the jobs' own limits, for native code that never returns to Python: a task runs the
    # jobs of one scenario (loaded once), so its backstop is the sum of their limits plus the grace
    def kill_after(item):
        jobs_ = item if isinstance(item, tuple) else (item,)
        return len(jobs_) * config.timeout_s + config.kill_grace_s if config.timeout_s else None

    pool = make_pool(config.workers, config.ray_address, kill_after, config.start_method)
    _write_config(out, {
        "started_at": datetime.now(UTC).isoformat(timespec="seconds"), "version": __version__,
        "host": socket.gethostname(), "python": sys.version.split()[0], "argv": sys.argv,
        "bench": _config_dict(config), "backend": pool.name, "workers": pool.workers,
        "scenario_files": len(files), "jobs": len(jobs), "jobs_to_run": len(todo), "planners": resolved})

    bar = None
    if config.progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), initial=summary.skipped, unit="job", desc="bench", dynamic_ncols=True,
                   file=sys.stderr)
    t0 = time.perf_counter()

    def record(row: dict) -> None:
        table.append(row)
        summary.ran += 1
        summary.outcomes[row["outcome"]] += 1
        summary.failures += row["outcome"] in FAILURES
        if bar is not None:
            bar.set_postfix(failures=summary.failures, last=row["outcome"], refresh=False)
            bar.update(1)

    def failed(job, exc) -> dict:
        if isinstance(exc, TaskKilled):
            return failure_row(job, "timeout", f"job exceeded its {config.timeout_s:g} s limit inside native code; "
                                               f"{exc}")
        first = (str(exc).splitlines() or [""])[0]
        return failure_row(job, "error", f"worker failed: {type(exc).__name__}: {first}")

    try:
        # one task per scenario; a task that failed as a whole (a worker that died, a task killed in
        # native code) has written nothing: its jobs run again one by one, so each gets its own row
        alone = []
        for group, rows, exc in pool.imap_unordered(run_group, group_jobs(todo)):
            if exc is not None and len(group) > 1:
                alone.extend(group)
                continue
            for row in rows if exc is None else [failed(group[0], exc)]:
                record(row)
        for job, row, exc in pool.imap_unordered(run_job, alone) if alone else ():
            record(row if exc is None else failed(job, exc))
    finally:
        summary.wall_s = time.perf_counter() - t0
        pool.close()
        if bar is not None:
            bar.close()
    return summary
