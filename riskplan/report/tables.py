"""Aggregations of a results table: outcome rates, feasibility, planning times, costs, disagreements.

Pure python / numpy on the typed rows of :class:`riskplan.bench.table.ResultsTable`. A row's
*label* is its planner name, with ``/r<K>`` appended when the table holds that planner with more
than one replanning period (e.g. ``frenetix/r3`` and ``frenetix/r1``).
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from riskplan.report.paper import OUTCOME_KEYS

COST_COLUMNS = {"obstacle_distance": "obstacle_cost", "steering_rate": "steering_rate", "long_jerk": "long_jerk"}
"""Fig. "costs" terms -> results columns (obstacle_cost: mean inverse squared clearance; steering_rate:
mean |d delta / dt| [rad/s]; long_jerk: mean |da/dt| [m/s^3])."""


def latest_rows(rows: list[dict]) -> list[dict]:
    """One row per job key (scenario, planner, predictor, replan_every), the last one winning."""
    out = {}
    for row in rows:
        out[(row["scenario"], row["planner"], row["predictor"], int(row["replan_every"]))] = row
    return list(out.values())


def label_rows(rows: list[dict]) -> list[dict]:
    """Copies of the rows with a ``label`` (planner, or planner/r<K> where a planner has several K)."""
    periods = defaultdict(set)
    for row in rows:
        periods[row["planner"]].add(int(row["replan_every"]))
    out = []
    for row in rows:
        label = row["planner"] if len(periods[row["planner"]]) == 1 else f"{row['planner']}/r{row['replan_every']}"
        out.append({**row, "label": label})
    return out


def labels(rows: list[dict]) -> list[str]:
    """Labels in order of first appearance."""
    return list(dict.fromkeys(r["label"] for r in rows))


def paper_outcome(outcome: str) -> str:
    """The paper's four categories: harness failures (error, timeout) count as invalid."""
    return outcome if outcome in OUTCOME_KEYS else "invalid"


def outcome_table(rows: list[dict]) -> list[dict]:
    """Per label: runs, counts and percentages of success / time_limit / collision / invalid, harness failures."""
    out = []
    for lab in labels(rows):
        sel = [r for r in rows if r["label"] == lab]
        n = len(sel)
        entry = {"label": lab, "runs": n, "harness_failures": sum(r["outcome"] in ("error", "timeout") for r in sel),
                 "replan_every": "/".join(str(k) for k in sorted({int(r["replan_every"]) for r in sel}))}
        for key in OUTCOME_KEYS:
            c = sum(paper_outcome(r["outcome"]) == key for r in sel)
            entry[key] = c
            entry[f"{key}_pct"] = 100.0 * c / n if n else math.nan
        out.append(entry)
    return out


def at_fault_table(rows: list[dict]) -> list[dict]:
    """Per label: collisions split into at fault / not at fault / unknown (rows without the flag)."""
    out = []
    for lab in labels(rows):
        col = [r for r in rows if r["label"] == lab and r["outcome"] == "collision"]
        n = sum(r["label"] == lab for r in rows)
        at = sum(r.get("at_fault") is True for r in col)
        out.append({"label": lab, "runs": n, "collisions": len(col), "at_fault": at,
                    "not_at_fault": sum(r.get("at_fault") is False for r in col),
                    "unknown": sum(r.get("at_fault") is None for r in col),
                    "at_fault_pct": 100.0 * at / n if n else math.nan})
    return out


def prediction_time_table(rows: list[dict]) -> list[dict]:
    """Per label: median over runs of the per-run median predictor call [ms] and of the preparation [s]."""
    out = []
    for lab in labels(rows):
        sel = [r for r in rows if r["label"] == lab]
        med = _finite(r.get("predict_ms_median") for r in sel)
        prep = _finite(r.get("predict_prepare_s") for r in sel)
        out.append({"label": lab, "predict_ms_median": float(np.median(med)) if med.size else math.nan,
                    "prepare_s_median": float(np.median(prep)) if prep.size else math.nan,
                    "prepare_s_total": float(prep.sum()) if prep.size else math.nan})
    return out


def feasibility_table(rows: list[dict]) -> list[dict]:
    """Per label: runs with a feasibility verdict, feasible ones, rate [%]."""
    out = []
    for lab in labels(rows):
        checked = [r for r in rows if r["label"] == lab and r["feasible"] is not None]
        ok = sum(bool(r["feasible"]) for r in checked)
        out.append({"label": lab, "checked": len(checked), "feasible": ok,
                    "rate_pct": 100.0 * ok / len(checked) if checked else math.nan})
    return out


def commonroad_table(rows: list[dict]) -> list[dict]:
    """Per label: success both ways and the CommonRoad benchmark cost.

    ``success``: the project's judge (goal reached, no collision); ``cr_valid``: CommonRoad's
    ``valid_solution`` (goal reached, no collision and a feasible trajectory), over the runs it
    checked; ``agree``: runs where CommonRoad's verdict equals the judge's success with a feasible
    trajectory; ``cost_median``: median ``cr_cost`` of the valid runs.
    """
    out = []
    for lab in labels(rows):
        sel = [r for r in rows if r["label"] == lab]
        checked = [r for r in sel if r.get("cr_valid") is not None]
        valid = [r for r in checked if r["cr_valid"]]
        agree = sum(bool(r["cr_valid"]) == (r["outcome"] == "success" and bool(r.get("feasible"))) for r in checked)
        costs = _finite(r.get("cr_cost") for r in valid)
        out.append({"label": lab, "runs": len(sel), "success": sum(r["outcome"] == "success" for r in sel),
                    "checked": len(checked), "cr_valid": len(valid), "agree": agree,
                    "cost_median": float(np.median(costs)) if costs.size else math.nan,
                    "cost_function": next((r.get("cost_function") for r in checked if r.get("cost_function")), "")})
    return out


def _finite(values) -> np.ndarray:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    return arr[np.isfinite(arr)]


def timing_table(rows: list[dict]) -> list[dict]:
    """Per label: distribution over runs of the per-run median and p95 planning time [ms], overall max."""
    out = []
    for lab in labels(rows):
        sel = [r for r in rows if r["label"] == lab and r["plan_calls"] > 0]
        med, p95, mx = (_finite(r[c] for r in sel) for c in ("plan_ms_median", "plan_ms_p95", "plan_ms_max"))
        stages = defaultdict(list)
        for r in sel:
            for k, v in r["stage_ms"].items():
                stages[k].append(v)
        out.append({"label": lab, "runs": len(sel), "calls": int(sum(r["plan_calls"] for r in sel)),
                    "median_of_medians": float(np.median(med)) if med.size else math.nan,
                    "p95_of_medians": float(np.percentile(med, 95)) if med.size else math.nan,
                    "median_of_p95": float(np.median(p95)) if p95.size else math.nan,
                    "max": float(mx.max()) if mx.size else math.nan,
                    "stages": {k: float(np.median(v)) for k, v in stages.items()}})
    return out


def normalised_costs(rows: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    """Fig. "costs": each cost divided by its maximum over all runs (of all labels) that drove.

    Returns
    -------
    {term: {label: (n,) values in [0, 1]}} for the terms of :data:`COST_COLUMNS`
    """
    drove = [r for r in rows if r["steps"] > 1]
    out = {}
    for term, col in COST_COLUMNS.items():
        vals = _finite(r[col] for r in drove)
        top = float(vals.max()) if vals.size and vals.max() > 0 else 1.0
        out[term] = {lab: _finite(r[col] for r in drove if r["label"] == lab) / top for lab in labels(rows)}
    return out


def box_stats(values: np.ndarray) -> tuple[float, float, float, float, float]:
    """(min, lower quartile, median, upper quartile, max) of ``values`` (NaN when empty)."""
    if values.size == 0:
        return (math.nan,) * 5
    q = np.percentile(values, [0, 25, 50, 75, 100])
    return tuple(float(v) for v in q)


def disagreements(rows: list[dict]) -> list[dict]:
    """Scenarios where the labels' outcomes differ: {scenario, label: outcome, ...}, sorted by scenario."""
    by = defaultdict(dict)
    for r in rows:
        by[r["scenario"]][r["label"]] = r["outcome"]
    labs = labels(rows)
    out = []
    for scenario in sorted(by):
        outcomes = by[scenario]
        if len(set(outcomes.values())) > 1 or len(outcomes) < len(labs):
            out.append({"scenario": scenario, **{lab: outcomes.get(lab, "-") for lab in labs}})
    return out


def reference_agreement(rows: list[dict], reference: dict[str, str], label: str) -> dict:
    """Per-scenario comparison of ``label``'s outcomes with a reference ({scenario: outcome})."""
    ours = {r["scenario"]: paper_outcome(r["outcome"]) for r in rows if r["label"] == label}
    common = sorted(set(ours) & set(reference))
    same = [s for s in common if ours[s] == reference[s]]
    confusion = defaultdict(int)
    for s in common:
        confusion[(reference[s], ours[s])] += 1
    return {"label": label, "common": len(common), "same": len(same),
            "differ": [(s, reference[s], ours[s]) for s in common if ours[s] != reference[s]],
            "confusion": dict(confusion)}
