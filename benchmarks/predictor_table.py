"""The same planners under several predictors, side by side (Markdown and a PNG figure).

    .venv/bin/python benchmarks/predictor_table.py \
        --run ground-truth=benchmarks/results/dev600_gt/results.csv \
        --run wale-net=benchmarks/results/dev600_wale/results.csv \
        --planners hybrid,rbfn-only,mpc-only,frenetix \
        --prefix-of benchmarks/lists/dev-600-shuffled.txt --figure OUT.png

Each run is one ``riskplan bench`` results table with one predictor. Only scenarios that every named
planner ran in every run are counted (with ``--prefix-of LIST``: the longest prefix of LIST that
they all ran, a uniform random sample when LIST is shuffled), so a column differs from the next only
by the predictor. Rates carry Wilson 95 % intervals; in every run the first planner is compared with
each other one by an exact McNemar test on the per-scenario collision outcome
(riskplan.report.stats.paired_tests). The figure draws the collision rate (its at-fault part solid, the rest
light) with the interval, one group per predictor.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from riskplan.bench.jobs import read_scenario_list
from riskplan.report.stats import paired_tests, wilson_interval

NEEDED = {"scenario", "planner", "outcome", "at_fault"}


def _fail(message: str) -> None:
    """One error line on stderr and exit status 2 (bad input)."""
    print(f"predictor_table: error: {message}", file=sys.stderr)
    sys.exit(2)


def _load(label: str, path: str, names: list[str]) -> dict[str, dict[str, dict]]:
    """Rows of ``path`` by planner then scenario; one error line and exit 2 on a bad file."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        _fail(f"cannot read {path} ({label}): {exc.strerror}")
    if not rows or NEEDED - set(rows[0]):
        _fail(f"{path} ({label}) is not a riskplan bench table with rows")
    by = {p: {r["scenario"]: r for r in rows if r["planner"] == p} for p in names}
    absent = [p for p in names if not by[p]]
    if absent:
        _fail(f"{path} ({label}) has no rows of {', '.join(absent)}")
    return by


def common_scenarios(runs: dict[str, dict[str, dict[str, dict]]], order: list[str] | None) -> list[str]:
    """Scenarios every planner ran in every run; with ``order`` its longest prefix among them."""
    sets = [set(rows) for by in runs.values() for rows in by.values()]
    done = set.intersection(*sets)
    if order is None:
        return sorted(done)
    k = next((i for i, s in enumerate(order) if s not in done), len(order))
    return list(order[:k])


def rates(rows: list[dict]) -> dict[str, float | int]:
    """Counts and Wilson intervals of one planner's rows (a list of one row per scenario)."""
    n = len(rows)
    col = sum(r["outcome"] == "collision" for r in rows)
    af = sum(r["outcome"] == "collision" and r["at_fault"] == "true" for r in rows)
    suc = sum(r["outcome"] == "success" for r in rows)
    c_lo, c_hi = wilson_interval(col, n)
    s_lo, s_hi = wilson_interval(suc, n)
    return {"n": n, "collision": col, "at_fault": af, "success": suc,
            "collision_lo": c_lo, "collision_hi": c_hi, "success_lo": s_lo, "success_hi": s_hi}


def _cell(k: int, n: int, lo: float, hi: float) -> str:
    return f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def figure(table: dict[str, dict[str, dict]], names: list[str], path: Path) -> Path:
    """Grouped bars: one group per run (predictor), one bar per planner; collision % with its interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(table)
    width = 0.8 / len(names)
    colors = ["#c0392b", "#3b75af", "#7fb77e", "#f0a04b", "#8e6bb5", "#7f7f7f"]
    fig, ax = plt.subplots(figsize=(2.2 + 2.0 * len(labels), 4.0))
    for j, p in enumerate(names):
        xs = [i + (j - (len(names) - 1) / 2) * width for i in range(len(labels))]
        st = [table[lab][p] for lab in labels]
        tot = [100 * s["collision"] / s["n"] for s in st]
        af = [100 * s["at_fault"] / s["n"] for s in st]
        err = [[t - 100 * s["collision_lo"] for t, s in zip(tot, st, strict=True)],
               [100 * s["collision_hi"] - t for t, s in zip(tot, st, strict=True)]]
        c = colors[j % len(colors)]
        ax.bar(xs, af, width, color=c, label=f"{p} (solid: at fault)")
        ax.bar(xs, [t - a for t, a in zip(tot, af, strict=True)], width, bottom=af, color=c, alpha=0.35)
        ax.errorbar(xs, tot, yerr=err, fmt="none", ecolor="black", capsize=3, lw=1)
    n = table[labels[0]][names[0]]["n"]
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel("collisions [% of scenarios], 95 % CI")
    ax.set_title(f"Collision rate by predictor\n({n} scenarios, every planner in every column)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=CSV",
                    help="a predictor's label and its bench results table; repeat for each predictor")
    ap.add_argument("--planners", default="hybrid,frenetix",
                    help="planner names, comma-separated (the first is compared with each other)")
    ap.add_argument("--prefix-of", metavar="LIST", help="count only the longest common prefix of this list")
    ap.add_argument("--figure", metavar="PNG", help="write the grouped collision-rate figure here")
    args = ap.parse_args(argv)
    names = args.planners.split(",")
    if len(set(names)) != len(names) or not all(names):
        _fail(f"--planners needs different non-empty names, got {args.planners!r}")
    runs: dict[str, dict[str, dict[str, dict]]] = {}
    for spec in args.run:
        label, sep, path = spec.partition("=")
        if not sep or not label or not path:
            _fail(f"--run needs LABEL=CSV, got {spec!r}")
        if label in runs:
            _fail(f"--run label {label!r} given twice")
        runs[label] = _load(label, path, names)
    order = None
    if args.prefix_of:
        try:
            order = read_scenario_list(args.prefix_of)
        except OSError as exc:
            _fail(f"cannot read {args.prefix_of}: {exc.strerror}")
    common = common_scenarios(runs, order)
    if not common:
        _fail("no scenario was run by every planner in every run")
    where = f"the first {len(common)} of {args.prefix_of}" if order is not None else f"{len(common)} scenarios"
    print(f"{where}, every planner under every predictor\n")
    table = {lab: {p: rates([by[p][s] for s in common]) for p in names} for lab, by in runs.items()}
    head = " | ".join(f"{lab}: collision % [95 % CI] (at fault) | {lab}: success %" for lab in runs)
    print(f"| planner | {head} |")
    print("|---|" + "---|---|" * len(runs))
    for p in names:
        cells = []
        for lab in runs:
            s = table[lab][p]
            cells.append(f"{_cell(s['collision'], s['n'], s['collision_lo'], s['collision_hi'])} ({s['at_fault']}) "
                         f"| {_cell(s['success'], s['n'], s['success_lo'], s['success_hi'])}")
        print(f"| {p} | " + " | ".join(cells) + " |")
    a = names[0]
    for lab, by in runs.items():
        rows = [dict(by[p][s], label=p) for p in names for s in common]
        tests = [t for t in paired_tests(rows, lambda r: r["outcome"] == "collision") if t["a"] == a]
        parts = []
        for t in tests:
            nb = table[lab][t["b"]]["collision"]
            ratio = f"{table[lab][a]['collision'] / nb:.2f}" if nb else "undefined"
            parts.append(f"{t['b']}: ratio {ratio}, {t['only_a']} vs {t['only_b']} discordant, p = {t['p']:.2g}")
        if parts:
            print(f"\n- {lab}, collisions of {a} against " + "; ".join(parts))
    if args.figure:
        print(f"\nfigure: {figure(table, names, Path(args.figure))}")


if __name__ == "__main__":
    main()
