"""Benchmark of the collision-probability kernels on a planning-cycle batch (one core).

Run:  .venv/bin/python benchmarks/bench_risk.py [--repeats 7]

Writes benchmarks/results/risk.md (a markdown section) and prints it. The threaded row runs first,
on all CPUs; then the process pins itself to one CPU for the single-threaded rows. Both wall-clock
and CPU time are reported (medians over repeats): the machine may run other work in the
background, and CPU time is the less disturbed of the two figures.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import subprocess
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from riskplan.risk import (  # noqa: E402
    collision_probability,
    collision_probability_polygon,
    gauss_legendre_probability,
    loop_choice,  # noqa: E402
    mahalanobis_probability,
    rectangle_polygon,
)
from riskplan.risk.kernel import METHOD_BATCHED, METHOD_EXACT  # noqa: E402

EGO_SIZE = np.array([4.508, 1.61])  # BMW 320i (commonroad vehicle id 2)
OBS_SIZE = np.array([4.5, 1.9])


def planning_scene(c: int = 2000, t: int = 30, m: int = 10, seed: int = 0, obs_var_max: float = 2.0):
    """Ego candidates (C, T, 1, ...) fanning out ahead; obstacles (1, T, M, ...) within ~50 m.

    Candidates: constant speed 2-15 m/s and constant curvature |k| <= 0.08 1/m over 3 s (dt 0.1 s),
    ego covariance growing 0.05 -> 0.2 m^2 (isotropic). Obstacles: start uniform in a 100 m x 100 m
    square around the ego, constant velocity up to ~14 m/s, heading along the velocity, covariance
    growing from 0.1 I to ``obs_var_max`` I m^2 plus a random along-track elongation.
    """
    rng = np.random.default_rng(seed)
    tt = np.arange(1, t + 1) * 0.1
    v = rng.uniform(2.0, 15.0, c)
    k = rng.uniform(-0.08, 0.08, c)
    s = v[:, None] * tt[None]
    hd = k[:, None] * s
    kk = np.where(np.abs(k) < 1e-9, 1e-9, k)[:, None]
    exy = np.stack([np.sin(hd) / kk, (1 - np.cos(hd)) / kk], -1)[:, :, None, :]
    ehd = hd[:, :, None]
    ecov = (0.05 + 0.05 * tt)[None, :, None, None, None] * np.eye(2)
    o0 = rng.uniform(-50.0, 50.0, (m, 2))
    ov = rng.uniform(-10.0, 10.0, (m, 2))
    oxy = (o0[None] + ov[None] * tt[:, None, None])[None]
    ohd = np.broadcast_to(np.arctan2(ov[:, 1], ov[:, 0])[None, None], (1, t, m))
    var = 0.1 + (obs_var_max - 0.1) * tt / tt[-1]
    c_, s_ = np.cos(ohd[0]), np.sin(ohd[0])
    along = 1.0 + rng.uniform(0.0, 1.0, m)[None, :]
    ocov = np.empty((1, t, m, 2, 2))
    ocov[0, :, :, 0, 0] = var[:, None] * (along * c_**2 + s_**2)
    ocov[0, :, :, 1, 1] = var[:, None] * (along * s_**2 + c_**2)
    ocov[0, :, :, 0, 1] = ocov[0, :, :, 1, 0] = var[:, None] * (along - 1.0) * c_ * s_
    return (exy, ehd, ecov, EGO_SIZE, oxy, ohd, ocov, OBS_SIZE)


def near_scene(n: int = 60000, seed: int = 1, sig_lo: float = 0.3, sig_hi: float = 1.5):
    """Worst case for pruning: every pair within a few metres (random headings, correlations)."""
    rng = np.random.default_rng(seed)
    exy = np.zeros((n, 2))
    ang = rng.uniform(-np.pi, np.pi, n)
    sig = np.exp(rng.uniform(np.log(sig_lo), np.log(sig_hi), n))
    d = rng.uniform(0.0, 5.0, n) + 4.0 * sig * rng.uniform(0.0, 1.0, n)
    oxy = d[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    rho = rng.uniform(-0.9, 0.9, n)
    cov = np.empty((n, 2, 2))
    cov[:, 0, 0] = sig**2
    cov[:, 1, 1] = (0.6 * sig) ** 2
    cov[:, 0, 1] = cov[:, 1, 0] = rho * 0.6 * sig**2
    return (exy, rng.uniform(-np.pi, np.pi, n), 0.5 * cov, EGO_SIZE, oxy, rng.uniform(-np.pi, np.pi, n),
            0.5 * cov, OBS_SIZE)


def wide_scene(n: int = 60000, seed: int = 3, sig_lo: float = 0.5, sig_hi: float = 1.5):
    """Wide uncertainty, as under a real predictor: every pair close, both vehicles uncertain.

    Per vehicle an independent standard deviation sigma in [0.5, 1.5] m (log-uniform) along its
    heading and 0.4-1 sigma across it, so the relative covariance has sigma up to ~2.1 m; centre
    distance 0-10 m (uniform), random headings. No pair is prunable at the default budget.
    """
    rng = np.random.default_rng(seed)

    def cov(hd):
        s1 = np.exp(rng.uniform(np.log(sig_lo), np.log(sig_hi), n))
        s2 = s1 * rng.uniform(0.4, 1.0, n)
        c, s = np.cos(hd), np.sin(hd)
        out = np.empty((n, 2, 2))
        out[:, 0, 0] = (s1 * c) ** 2 + (s2 * s) ** 2
        out[:, 1, 1] = (s1 * s) ** 2 + (s2 * c) ** 2
        out[:, 0, 1] = out[:, 1, 0] = (s1**2 - s2**2) * c * s
        return out

    ehd = rng.uniform(-np.pi, np.pi, n)
    ohd = rng.uniform(-np.pi, np.pi, n)
    ang = rng.uniform(-np.pi, np.pi, n)
    d = rng.uniform(0.0, 10.0, n)
    oxy = d[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    return (np.zeros((n, 2)), ehd, cov(ehd), EGO_SIZE, oxy, ohd, cov(ohd), OBS_SIZE)


def numpy_closed_form(exy, ehd, ecov, esize, oxy, ohd, ocov, osize):
    """The same closed form in plain numpy + ``scipy.special.owens_t`` (the comparison baseline).

    Flat batches (n, ...) of rectangles: Minkowski sum of the two rotated rectangles by merging
    their edge vectors in angle order, whitening with the Cholesky factor of ``ecov + ocov``, then
    the triangle-fan formula ``P = w - sum_k sgn(h_k) [T(h_k, tb_k / h_k) - T(h_k, ta_k / h_k)]``
    (``w`` = 1 if the origin is inside), clipped to [0, 1]. No pruning, no error budget.
    """
    from scipy.special import owens_t

    n = len(exy)

    def rect(size, hd):
        h = 0.5 * np.asarray(size, dtype=float)
        body = np.array([[-h[0], -h[1]], [h[0], -h[1]], [h[0], h[1]], [-h[0], h[1]]])   # CCW
        c, s = np.cos(hd)[:, None], np.sin(hd)[:, None]
        return np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1]], -1)

    a = rect(esize, ehd)
    b = -rect(osize, ohd)                         # -B, still CCW
    edges = np.concatenate([np.roll(a, -1, 1) - a, np.roll(b, -1, 1) - b], 1)      # (n, 8, 2)
    ang = np.mod(np.arctan2(edges[..., 1], edges[..., 0]), 2 * np.pi)
    order = np.argsort(ang, axis=1)
    edges = np.take_along_axis(edges, order[..., None], 1)

    def lowest(p):
        key = p[..., 1] * 1e6 + p[..., 0]           # lowest y, then lowest x
        return np.take_along_axis(p, np.argmin(key, 1)[:, None, None], 1)[:, 0]

    start = lowest(a) + lowest(b)
    verts = start[:, None] + np.concatenate([np.zeros((n, 1, 2)), np.cumsum(edges[:, :-1], 1)], 1)
    mu = np.asarray(oxy, dtype=float) - np.asarray(exy, dtype=float)
    S = np.asarray(ecov, dtype=float) + np.asarray(ocov, dtype=float)
    l11 = np.sqrt(S[:, 0, 0])
    l21 = S[:, 1, 0] / l11
    l22 = np.sqrt(np.maximum(S[:, 1, 1] - l21**2, 1e-300))
    zx = (verts[..., 0] - mu[:, None, 0]) / l11[:, None]
    zy = (verts[..., 1] - mu[:, None, 1] - l21[:, None] * zx) / l22[:, None]
    ax, ay = zx, zy
    bx, by = np.roll(zx, -1, 1), np.roll(zy, -1, 1)
    dx, dy = bx - ax, by - ay
    ll = np.maximum(np.hypot(dx, dy), 1e-300)
    hs = (ax * by - ay * bx) / ll
    ta = (ax * dx + ay * dy) / ll
    tb = (bx * dx + by * dy) / ll
    h = np.maximum(np.abs(hs), 1e-300)
    dterm = owens_t(h, tb / h) - owens_t(h, ta / h)
    inside = (hs > 0).all(1)
    p = inside.astype(float) - np.sum(np.sign(hs) * dterm, 1)
    return np.clip(p, 0.0, 1.0)


def pair_by_pair(exy, ehd, ecov, esize, oxy, ohd, ocov, osize, method: int = METHOD_EXACT):
    """The exact kernel evaluating each pair's Owen's T terms where it meets them (``METHOD_EXACT``),
    or with ``method=METHOD_BATCHED`` the loop that batches them across pairs
    (:mod:`riskplan.risk.batched`); the default is chosen by instruction set
    (:mod:`riskplan.risk.loop_choice`)."""
    return collision_probability_polygon(exy, ehd, ecov, rectangle_polygon(esize), oxy, ohd, ocov,
                                         rectangle_polygon(osize), validate=False, _method=method)


def timed(fn, repeats: int, clock=time.thread_time):
    fn()  # warm-up (numba compile / cache load)
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), clock()
        out = fn()
        cpu.append(clock() - c0)
        wall.append(time.perf_counter() - w0)
    return out, float(np.median(wall)), float(np.median(cpu))


def machine() -> dict[str, str]:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}  # GNU nproc honours it
        nproc = subprocess.run(["nproc"], capture_output=True, text=True, env=env).stdout.strip()
        up = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc, up = str(os.cpu_count()), "n/a"
    return dict(model=model, nproc=nproc, uptime=up, python=platform.python_version())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "risk.md")
    ap.add_argument("--wide-only", action="store_true",
                    help="only the wide-uncertainty rows (printed, risk.md is not written)")
    args = ap.parse_args()
    info_before = machine()
    r = args.repeats
    rows = []
    cpu_of: dict[str, float] = {}
    wall_of: dict[str, float] = {}

    def row(name, batch, fn, ref=None, reps=r, note="", clock=time.thread_time):
        out, wall, cpu = timed(fn, reps, clock)
        n = out.size
        err = ""
        if ref is not None:
            e = np.abs(np.clip(out, 0, 1) - ref)
            outside = int(((out < -1e-12) | (out > 1 + 1e-12)).sum())
            err = f"{e.max():.2e} | {100 * (e > 1e-3).mean():.2f} % | {outside}"
        else:
            err = "(reference) | | "
        cpu_of[f"{name} / {batch}"] = cpu
        wall_of[f"{name} / {batch}"] = wall
        rows.append(f"| {name} | {batch} | {n} | {1e3 * wall:.1f} | {1e3 * cpu:.1f} | {n / cpu:.3g} | {err} | {note} |")
        return out

    if not args.wide_only:
        scene = planning_scene()
        # precise reference first (single-threaded, not timed against the others), then the threaded
        # row while the process may still use every CPU, then pin to one CPU
        exact = collision_probability(*scene, prune=False, validate=False, prune_tol=1e-15)
        n_cpu = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        thr = max(2, n_cpu)
        row(f"exact, pruned, {thr} threads", "planning",
            lambda: collision_probability(*scene, validate=False, threads=thr), ref=exact,
            note=f"CPU = process time of all {thr} threads", clock=time.process_time)
        try:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
        except (AttributeError, OSError):
            pass
        row("exact, raw, precise rules", "planning",
            lambda: collision_probability(*scene, prune=False, validate=False, prune_tol=1e-15), ref=exact,
            note="prune_tol 1e-15 (reference of the errors)")
        row("exact, raw (every pair)", "planning", lambda: collision_probability(*scene, prune=False, validate=False),
            ref=exact, note="default budget 1e-12")
        pr = row("exact, pruned (default)", "planning", lambda: collision_probability(*scene, validate=False),
                 ref=exact, note="budget 1e-12: bound < 1e-12 -> 0")
        row("exact, pruned, precise rules", "planning",
            lambda: collision_probability(*scene, validate=False, prune_tol=1e-15), ref=exact,
            note="prune_tol 1e-15 (the default before 2026-12-13)")
        row("exact, pruned + validate", "planning", lambda: collision_probability(*scene), ref=exact)
        row("Mahalanobis approx.", "planning", lambda: mahalanobis_probability(*scene, validate=False), ref=exact)
        row("Gauss-Legendre 21 (own re-implementation of the published quadrature)", "planning",
            lambda: gauss_legendre_probability(*scene, validate=False), ref=exact, reps=max(3, r // 2))
        near_frac = float((pr > 0).mean())

        scene2 = planning_scene(obs_var_max=0.5)
        ex2 = row("exact, raw, precise rules", "planning, obs cov <= 0.5 m^2",
                  lambda: collision_probability(*scene2, prune=False, validate=False, prune_tol=1e-15))
        pr2 = row("exact, pruned", "planning, obs cov <= 0.5 m^2",
                  lambda: collision_probability(*scene2, validate=False), ref=ex2)
        near_frac2 = float((pr2 > 0).mean())

        ns = near_scene()
        exn = collision_probability(*ns, validate=False, prune_tol=1e-15)
        row("exact (no pair prunable)", "near pairs, sigma 0.3-1.5 m",
            lambda: collision_probability(*ns, validate=False), ref=exn)
        row("Mahalanobis approx.", "near pairs, sigma 0.3-1.5 m", lambda: mahalanobis_probability(*ns, validate=False),
            ref=exn)
        row("Gauss-Legendre 21 (own re-implementation of the published quadrature)", "near pairs, sigma 0.3-1.5 m",
            lambda: gauss_legendre_probability(*ns, validate=False), ref=exn)
        ns2 = near_scene(seed=2, sig_lo=0.05, sig_hi=0.2)
        exs = collision_probability(*ns2, validate=False, prune_tol=1e-15)
        row("exact (no pair prunable)", "near pairs, sigma 0.05-0.2 m",
            lambda: collision_probability(*ns2, validate=False), ref=exs)
        row("Mahalanobis approx.", "near pairs, sigma 0.05-0.2 m",
            lambda: mahalanobis_probability(*ns2, validate=False), ref=exs)
        row("Gauss-Legendre 21 (own re-implementation of the published quadrature)", "near pairs, sigma 0.05-0.2 m",
            lambda: gauss_legendre_probability(*ns2, validate=False), ref=exs)

    if args.wide_only:
        try:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
        except (AttributeError, OSError):
            pass
    wsc = wide_scene()
    exw = collision_probability(*wsc, validate=False, prune_tol=1e-15)
    row("exact (default budget)", "wide, sigma 0.5-1.5 m each", lambda: collision_probability(*wsc, validate=False),
        ref=exw)
    row("exact, precise rules", "wide, sigma 0.5-1.5 m each",
        lambda: collision_probability(*wsc, validate=False, prune_tol=1e-15), ref=exw)
    row("exact, pair by pair (METHOD_EXACT)", "wide, sigma 0.5-1.5 m each",
        lambda: pair_by_pair(*wsc), ref=exw, note="default budget, Owen's T at each edge")
    row("exact, batched (METHOD_BATCHED)", "wide, sigma 0.5-1.5 m each",
        lambda: pair_by_pair(*wsc, method=METHOD_BATCHED), ref=exw,
        note="default budget, quadratures binned across pairs")
    row("numpy + scipy.special.owens_t", "wide, sigma 0.5-1.5 m each", lambda: numpy_closed_form(*wsc), ref=exw,
        reps=max(3, r // 2), note="plain closed form (baseline)")
    wide_k = "exact (default budget) / wide, sigma 0.5-1.5 m each"
    wide_np = "numpy + scipy.special.owens_t / wide, sigma 0.5-1.5 m each"

    if args.wide_only:
        print(f"{info_before['uptime']}\n" + "\n".join(rows))
        print(f"{60000 / cpu_of[wide_k]:.3g} pairs/s; {cpu_of[wide_np] / cpu_of[wide_k]:.2f}x numpy + scipy "
              f"(default loop: {loop_choice.REASON})")
        return

    info_after = machine()
    date = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "## Collision probability (riskplan.risk)",
        "",
        f"Command: `.venv/bin/python benchmarks/bench_risk.py --repeats {r}` (threaded row on all CPUs, "
        "the others pinned to one CPU, single-threaded numba kernels)",
        "",
        f"Machine: {info_before['model']}, nproc {info_before['nproc']}, Python {info_before['python']}; "
        f"date {date}.",
        f"Load before: `{info_before['uptime']}`; after: `{info_after['uptime']}` "
        "(other processes may share the CPUs; medians of the repeats, "
        "CPU = thread CPU time; with the load above, CPU time is inflated too, by sharing the cores' "
        "caches and execution units).",
        "",
        "Planning batch: 2000 candidates x 30 steps x 10 obstacles = 600,000 pairs (ego arrays "
        "(C, T, 1, ...), obstacles (1, T, M, ...)), obstacles within ~50 m, obstacle covariance 0.1 I "
        "growing to 2 I m^2 (x1-2 along track) over 3 s, ego 0.05-0.2 I m^2. "
        f"Pairs left after pruning: {100 * near_frac:.1f} % (with obstacle covariance <= 0.5 m^2: "
        f"{100 * near_frac2:.1f} %).",
        "Errors are against the exact raw result of the same batch with the precise rules (prune_tol 1e-15; "
        "for approximations: clipped to [0, 1]; 'outside' counts raw values outside [-1e-12, 1 + 1e-12]). "
        "Default error budget `prune_tol = 1e-12`: pairs whose rigorous bound is below it are 0, Owen's T "
        "rules accurate to 1e-14 per evaluation, edge terms bounded below 1e-12/64 skipped.",
        "",
        "| method | batch | pairs | wall [ms] | CPU [ms] | pairs/s (CPU) | max abs error | "
        "share > 1e-3 | outside [0,1] | note |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Summary against the issue's floors (CPU time, one core, unless stated):",
        f"- raw exact throughput {600000 / cpu_of['exact, raw (every pair) / planning']:.3g} /s "
        f"({600000 / cpu_of['exact, raw, precise rules / planning']:.3g} /s with the precise rules; floor 5e5 /s).",
        f"- pruned planning batch {1e3 * cpu_of['exact, pruned (default) / planning']:.1f} ms on one core "
        f"(target < 50 ms; precise rules {1e3 * cpu_of['exact, pruned, precise rules / planning']:.1f} ms; "
        f"{1e3 * cpu_of['exact, pruned / planning, obs cov <= 0.5 m^2']:.1f} ms with obstacle "
        f"covariance <= 0.5 m^2); {1e3 * wall_of[f'exact, pruned, {thr} threads / planning']:.1f} ms wall with "
        f"{thr} threads. Its cost is dominated by the pairs the bound cannot prune: "
        f"{1e6 * cpu_of['exact (no pair prunable) / near pairs, sigma 0.3-1.5 m'] / 60000:.2f} us per close pair "
        "(sigma 0.3-1.5 m), about 6 edges per pair within reach of the mean, two Owen's T evaluations "
        "(4-11 Gauss-Legendre nodes each) and up to three normal tails per edge. The default (fast) path "
        "computes each exp(-x^2/2) of an edge once and shares it between the Owen's T rules and the tails "
        "(a Mills-ratio polynomial instead of erfc); every exp is riskplan.risk.vexp (arithmetic, so the "
        "quadrature loops vectorise).",
        f"- wide uncertainty (both vehicles sigma 0.5-1.5 m, all pairs within 10 m, as under a real predictor): "
        f"{60000 / cpu_of[wide_k]:.3g} pair evaluations / s on one core (issue 14 floor 1e6), "
        f"{cpu_of[wide_np] / cpu_of[wide_k]:.2f}x the plain numpy + scipy.special.owens_t closed form of the same "
        f"batch in the same run (floor 5x); default pair loop here: {loop_choice.REASON} "
        "(riskplan.risk.loop_choice).",
        "- In 'raw' mode every pair gets its Minkowski sum, Cholesky factor and all edges; only edge terms "
        "below the budget's edge cut are skipped (1e-12/64 by default, 1e-18 with the precise rules).",
        "",
    ]
    text = "\n".join(lines)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
