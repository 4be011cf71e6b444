"""``DIR/report.md`` and its PNG figures from ``DIR/results.csv``."""

from __future__ import annotations

import csv
import math
from collections import Counter
from pathlib import Path

from riskplan.bench.table import ResultsTable, TableError
from riskplan.report import figures
from riskplan.report.paper import (
    FRENETIX_QUICK50,
    OUTCOME_KEYS,
    PAPER_COSTS,
    PAPER_FEASIBILITY,
    PAPER_OUTCOMES,
)
from riskplan.report.stats import paired_tests, wilson_interval
from riskplan.report.tables import (
    at_fault_table,
    box_stats,
    commonroad_table,
    disagreements,
    feasibility_table,
    label_rows,
    labels,
    latest_rows,
    normalised_costs,
    outcome_table,
    paper_outcome,
    prediction_time_table,
    reference_agreement,
    timing_table,
)


def _f(value: float, digits: int = 1) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _md(header: list[str], body: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in body]
    return "\n".join(lines)


def read_reference(path: str | Path) -> dict[str, str]:
    """{scenario: outcome} from a per-scenario CSV with columns scenario_id (or scenario) and category (or outcome).

    Raises
    ------
    TableError when the file is missing or lacks those columns.
    """
    path = Path(path)
    if not path.is_file():
        raise TableError(f"no reference table {path}")
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        fields = reader.fieldnames or []
        s_col = "scenario_id" if "scenario_id" in fields else "scenario" if "scenario" in fields else None
        o_col = "category" if "category" in fields else "outcome" if "outcome" in fields else None
        if s_col is None or o_col is None:
            raise TableError(f"reference table {path} needs columns scenario_id/scenario and category/outcome")
        return {row[s_col]: paper_outcome(row[o_col]) for row in reader if row.get(s_col)}


def load_rows(directory: str | Path) -> list[dict]:
    """Typed, de-duplicated, labelled rows of ``DIR/results.csv``; TableError when there are none."""
    directory = Path(directory)
    if not directory.is_dir():
        raise TableError(f"results folder {directory} does not exist")
    rows = ResultsTable(directory).read(strict=True)
    if not rows:
        raise TableError(f"results table {ResultsTable(directory).path} has no rows")
    return label_rows(latest_rows(rows))


def write_report(directory: str | Path, reference_csv: str | Path | None = None,
                 reference_label: str = "frenetix") -> Path:
    """Write ``DIR/report.md`` and ``DIR/fig_*.png``; returns the report's path.

    Parameters
    ----------
    directory : results folder of ``riskplan bench``
    reference_csv : optional per-scenario outcomes of another implementation (e.g. the real Frenetix,
        /work/shared/measurements/frenetix_dev_quick50.csv), compared with the rows labelled ``reference_label``
        (or the first label starting with it)

    Raises
    ------
    TableError for a missing folder, a missing / empty / malformed table or reference.
    """
    directory = Path(directory)
    rows = load_rows(directory)
    reference = read_reference(reference_csv) if reference_csv else None
    labs = labels(rows)
    out: list[str] = ["# Benchmark report", ""]
    scen = sorted({r["scenario"] for r in rows})
    preds = sorted({r["predictor"] for r in rows})
    versions = sorted({r.get("version", "") for r in rows})
    hashes = sorted({f"{r['label']}={r.get('config_hash', '')}" for r in rows})
    out += [f"Source: `{ResultsTable(directory).path}` ({len(rows)} runs, {len(scen)} scenarios, "
            f"planners {', '.join(labs)}; predictor {', '.join(preds)}; riskplan {', '.join(versions)}; "
            f"config hashes {', '.join(hashes)}).", "",
            "Labels `planner/rK` mark a planner run with several replanning periods K [steps]. "
            "Numbers marked *paper* are the paper's own (its LaTeX source), not ours.", ""]

    # outcomes
    ref_bars = {}
    ot = outcome_table(rows)
    out += ["## Outcomes", "", "Ours (harness failures, i.e. error / timeout rows, are counted as invalid):", ""]
    out.append(_md(["planner", "replan every", "runs", "success", "time limit", "collision", "invalid",
                    "of which harness failures"],
                   [[e["label"], e["replan_every"], e["runs"]]
                    + [f"{e[k]} ({_f(e[k + '_pct'])} %)" for k in OUTCOME_KEYS]
                    + [e["harness_failures"]] for e in ot]))
    out += ["", "Wilson 95 % intervals of the rates [%]:", ""]

    def _wi(k, n):
        lo, hi = wilson_interval(k, n)
        return f"{_f(100 * k / n if n else math.nan)} [{_f(100 * lo)}, {_f(100 * hi)}]"

    out.append(_md(["planner", "success", "time limit", "collision", "invalid"],
                   [[e["label"]] + [_wi(e[k], e["runs"]) for k in OUTCOME_KEYS] for e in ot]))
    af = at_fault_table(rows)
    out += ["", "Collisions split as nuPlan's at-fault metric (not at fault: hit from behind by a replayed "
            "vehicle while stopped or slower than it; at fault: everything else, road boundary included; "
            "unknown: rows written before the split existed):", ""]
    out.append(_md(["planner", "collisions", "at fault", "not at fault", "unknown", "at-fault rate [95 % CI]"],
                   [[e["label"], e["collisions"], e["at_fault"], e["not_at_fault"], e["unknown"],
                     _wi(e["at_fault"], e["runs"])] for e in af]))
    if len(labs) > 1:
        out += ["", "Paired comparisons on the scenarios both planners ran: exact McNemar test (two-sided "
                "binomial test on the discordant scenarios; only A = the event for A but not for B):", ""]
        body = []
        for name, event in (("collision", lambda r: r["outcome"] == "collision"),
                            ("at-fault collision", lambda r: r["outcome"] == "collision" and r.get("at_fault") is True),
                            ("success", lambda r: r["outcome"] == "success")):
            for t in paired_tests(rows, event):
                body.append([name, t["a"], t["b"], t["n"], f"{_f(100 * t['a_rate'])} %", f"{_f(100 * t['b_rate'])} %",
                             t["only_a"], t["only_b"], f"{t['p']:.3g}"])
        out.append(_md(["outcome", "A", "B", "common scenarios", "rate A", "rate B", "only A", "only B", "p"], body))
    out += ["", "*Paper*, Fig. \"Aggregated success rate\" (% of its scenarios):", ""]
    out.append(_md(["planner (paper)", "success", "time limit", "collision", "invalid"],
                   [[k] + [_f(v[o], 2) for o in OUTCOME_KEYS] for k, v in PAPER_OUTCOMES.items()]))
    if reference is not None:
        n_ref = len(reference)
        counts = Counter(reference.values())
        ref_bars["real Frenetix\n(reference)"] = {k: 100.0 * counts.get(k, 0) / n_ref for k in OUTCOME_KEYS}
        target = next((lab for lab in labs if lab == reference_label), None) or \
            next((lab for lab in labs if lab.startswith(reference_label)), None)
        out += ["", f"Reference `{reference_csv}` ({n_ref} scenarios): "
                + ", ".join(f"{k} {counts.get(k, 0)}" for k in OUTCOME_KEYS)
                + " (frenetix.md, real Frenetix on quick-50: "
                + ", ".join(f"{k} {v}" for k, v in FRENETIX_QUICK50.items()) + ").", ""]
        for lab in [lab for lab in labs if lab.startswith(reference_label)] or ([target] if target else []):
            agree = reference_agreement(rows, reference, lab)
            out.append(f"- `{lab}` vs reference: same outcome in {agree['same']} of {agree['common']} common "
                       f"scenarios.")
            if agree["differ"]:
                out += ["", _md(["scenario", "reference", lab], [list(d) for d in agree["differ"]]), ""]
    fig = figures.outcome_bars(rows, directory / "fig_outcomes.png", ref_bars)
    out += ["", f"![outcomes]({fig.name})", ""]

    # feasibility
    ft = feasibility_table(rows)
    out += ["## Feasibility", "", "Drivability-checker feasibility of the driven trajectory (runs that drove "
            "and were checked):", ""]
    out.append(_md(["planner", "checked", "feasible", "rate"],
                   [[e["label"], e["checked"], e["feasible"], f"{_f(e['rate_pct'])} %"] for e in ft]))
    out += ["", "*Paper*: " + ", ".join(f"{k} {v}" for k, v in PAPER_FEASIBILITY.items()) + ".", ""]
    fig = figures.feasibility_bars(rows, directory / "fig_feasibility.png")
    out += [f"![feasibility]({fig.name})", ""]

    # CommonRoad's own verdict
    ct = commonroad_table(rows)
    if any(e["checked"] for e in ct):
        out += ["## CommonRoad validity and benchmark cost", "",
                "Success both ways: the project's judge (goal reached, no collision) and CommonRoad's "
                "`valid_solution` (goal reached, no collision *and* a feasible trajectory), with the median "
                "CommonRoad benchmark cost of the valid runs; `agree`: runs where CommonRoad's verdict equals "
                "judge success with a feasible trajectory.", ""]
        out.append(_md(["planner", "runs", "success (judge)", "checked", "CommonRoad valid", "agree",
                        "median cost"],
                       [[e["label"], e["runs"], e["success"], e["checked"], e["cr_valid"], e["agree"],
                         f"{e['cost_function']} {_f(e['cost_median'], 2)}"] for e in ct]))
        out.append("")

    # planning time
    tt = timing_table(rows)
    out += ["## Planning time", "", "Per-run median and p95 of the plan() wall time [ms] (the simulator times "
            "each call), their distribution over runs; stage medians [ms] pooled over runs:", ""]
    out.append(_md(["planner", "runs", "plan() calls", "median of run medians", "p95 of run medians",
                    "median of run p95", "max", "stage medians"],
                   [[e["label"], e["runs"], e["calls"], _f(e["median_of_medians"]), _f(e["p95_of_medians"]),
                     _f(e["median_of_p95"]), _f(e["max"]),
                     ", ".join(f"{k} {v:.1f}" for k, v in e["stages"].items())] for e in tt]))
    pt = prediction_time_table(rows)
    out += ["", "Prediction time (not part of the planning time): median over runs of the per-run median "
            "predictor call [ms]; per-scenario preparation [s] (WaleNet: computing the scenario's predictions "
            "once, or loading them from the cache):", ""]
    out.append(_md(["planner", "predictor call median [ms]", "preparation median [s]", "preparation total [s]"],
                   [[e["label"], _f(e["predict_ms_median"], 2), _f(e["prepare_s_median"], 2),
                     _f(e["prepare_s_total"], 1)] for e in pt]))
    fig = figures.plan_time_boxes(rows, directory / "fig_plan_times.png")
    out += ["", f"![planning time]({fig.name})", ""]

    # costs
    costs = normalised_costs(rows)
    out += ["## Costs", "", "Each cost divided by its maximum over all runs that drove (Fig. \"costs\"): "
            "obstacle distance = mean inverse squared clearance, steering rate = mean |d delta/dt|, "
            "longitudinal jerk = mean |da/dt|. Median [lower quartile, upper quartile]:", ""]
    body = []
    for lab in labs:
        cells = [lab]
        for term in figures.TERM_NAMES:
            lo, q1, med, q3, hi = box_stats(costs[term][lab])
            cells.append(f"{_f(med, 3)} [{_f(q1, 3)}, {_f(q3, 3)}]")
        body.append(cells)
    for name in PAPER_COSTS["obstacle_distance"]:
        cells = [f"{name} (*paper*)"]
        for term in figures.TERM_NAMES:
            lo, q1, med, q3, hi = PAPER_COSTS[term][name]
            cells.append(f"{med:g} [{q1:g}, {q3:g}]")
        body.append(cells)
    out.append(_md(["planner", "obstacle distance", "steering rate", "longitudinal jerk"], body))
    fig = figures.cost_boxes(rows, directory / "fig_costs.png")
    out += ["", f"![costs]({fig.name})", ""]

    # disagreements
    dis = disagreements(rows)
    out += ["## Where planners disagree", ""]
    if len(labs) < 2:
        out.append("Only one planner in the table.")
    elif not dis:
        out.append("All planners have the same outcome in every scenario.")
    else:
        out.append(f"{len(dis)} of {len(scen)} scenarios ('-': no row):")
        out += ["", _md(["scenario"] + labs, [[d["scenario"]] + [d[lab] for lab in labs] for d in dis])]
    out.append("")
    path = directory / "report.md"
    path.write_text("\n".join(out))
    return path
