"""PNG figures of a results table, like the paper's Fig. "Aggregated success rate" and Fig. "costs".

The paper's own numbers are drawn beside ours, hatched and labelled "paper". matplotlib (Agg) is
imported inside the functions only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from riskplan.report.paper import OUTCOME_KEYS, PAPER_COSTS, PAPER_FEASIBILITY_VALUE, PAPER_OUTCOMES
from riskplan.report.tables import feasibility_table, labels, normalised_costs, outcome_table

COLORS = {"success": "#4c9a2a", "time_limit": "#e69f00", "collision": "#c0392b", "invalid": "#7f7f7f"}
TERM_COLORS = {"obstacle_distance": "#3b75af", "steering_rate": "#7fb77e", "long_jerk": "#f0a04b"}
TERM_NAMES = {"obstacle_distance": "Obstacle distance", "steering_rate": "Steering rate",
              "long_jerk": "Longitudinal jerk"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def outcome_bars(rows: list[dict], path: Path, reference: dict[str, dict[str, float]] | None = None) -> Path:
    """Stacked outcome percentages per planner: ours, then the paper's (hatched), then ``reference`` bars.

    ``reference`` maps a bar name to percentages per outcome (e.g. the real Frenetix on quick-50).
    """
    plt = _plt()
    bars = [(f"{e['label']}\n(ours, n={e['runs']})", {k: e[f"{k}_pct"] for k in OUTCOME_KEYS}, "")
            for e in outcome_table(rows)]
    bars += [(f"{name}\n(paper)", vals, "//") for name, vals in PAPER_OUTCOMES.items()]
    for name, vals in (reference or {}).items():
        bars.append((name, vals, ".."))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.05 * len(bars) + 1.5), 4.2))
    x = np.arange(len(bars))
    bottom = np.zeros(len(bars))
    for key in OUTCOME_KEYS:
        vals = np.array([b[1].get(key, 0.0) for b in bars])
        for i, (_, _, hatch) in enumerate(bars):
            ax.bar(x[i], vals[i], bottom=bottom[i], color=COLORS[key], hatch=hatch, edgecolor="white",
                   label=key.replace("_", " ") if i == 0 else None)
            if vals[i] >= 6:
                ax.text(x[i], bottom[i] + vals[i] / 2, f"{vals[i]:.0f}", ha="center", va="center", fontsize=7,
                        color="white")
        bottom += vals
    ax.set_xticks(x, [b[0] for b in bars], fontsize=7)
    ax.set_ylabel("share of scenarios [%]")
    ax.set_ylim(0, 100)
    ax.set_title("Aggregated outcomes (hatched: the paper's own numbers)", fontsize=9)
    ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.22), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _grouped_boxes(ax, groups: list[str], stats_of, title: str) -> None:
    """Three boxes per group (one per cost term); ``stats_of(term, group)`` gives bxp stats or None."""
    width = 0.22
    for j, term in enumerate(TERM_NAMES):
        stats, pos = [], []
        for i, g in enumerate(groups):
            st = stats_of(term, g)
            if st is not None:
                stats.append(st)
                pos.append(i + (j - 1) * (width + 0.03))
        if stats:
            art = ax.bxp(stats, positions=pos, widths=width, showfliers=False, patch_artist=True)
            for box in art["boxes"]:
                box.set_facecolor(TERM_COLORS[term])
            for med in art["medians"]:
                med.set_color("black")
        ax.plot([], [], "s", color=TERM_COLORS[term], label=TERM_NAMES[term])
    ax.set_xticks(range(len(groups)), groups, fontsize=7)
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(title, fontsize=9)


def _bxp_from_values(values: np.ndarray) -> dict | None:
    if values.size == 0:
        return None
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    iqr = q3 - q1
    lo = float(values[values >= q1 - 1.5 * iqr].min())
    hi = float(values[values <= q3 + 1.5 * iqr].max())
    return {"whislo": lo, "q1": q1, "med": med, "q3": q3, "whishi": hi, "fliers": []}


def cost_boxes(rows: list[dict], path: Path) -> Path:
    """Box plots of the normalised costs per planner (ours), beside the paper's Fig. "costs"."""
    plt = _plt()
    costs = normalised_costs(rows)
    labs = labels(rows)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    _grouped_boxes(ax1, labs, lambda t, g: _bxp_from_values(costs[t][g]),
                   "ours: each cost / its max over all runs (whiskers 1.5 IQR)")
    paper = list(PAPER_COSTS["obstacle_distance"])

    def paper_stats(term, g):
        lo, q1, med, q3, hi = PAPER_COSTS[term][g]
        return {"whislo": lo, "q1": q1, "med": med, "q3": q3, "whishi": hi, "fliers": []}

    _grouped_boxes(ax2, paper, paper_stats, "the paper's Fig. \"costs\" (its own numbers)")
    ax1.set_ylabel("normalised cost")
    ax1.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def feasibility_bars(rows: list[dict], path: Path) -> Path:
    """Feasible share of the driven trajectories per planner (ours) and the paper's rates (hatched)."""
    plt = _plt()
    ours = [(f"{e['label']}\n(ours, n={e['checked']})", e["rate_pct"], "") for e in feasibility_table(rows)]
    paper = [(f"{k}\n(paper)", v, "//") for k, v in PAPER_FEASIBILITY_VALUE.items()]
    bars = ours + paper
    fig, ax = plt.subplots(figsize=(max(5.0, 1.0 * len(bars) + 1.5), 3.4))
    for i, (_, v, hatch) in enumerate(bars):
        ax.bar(i, 0 if np.isnan(v) else v, color="#3b75af", hatch=hatch, edgecolor="white")
        ax.text(i, (0 if np.isnan(v) else v) + 2, "-" if np.isnan(v) else f"{v:.0f} %", ha="center", fontsize=8)
    ax.set_xticks(range(len(bars)), [b[0] for b in bars], fontsize=7)
    ax.set_ylim(0, 110)
    ax.set_ylabel("feasible runs [%]")
    ax.set_title("Drivability-checker feasibility of the driven trajectory", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plan_time_boxes(rows: list[dict], path: Path) -> Path:
    """Box plots over runs of the per-run median and p95 planning time [ms] per planner (log scale)."""
    plt = _plt()
    labs = labels(rows)
    fig, axes = plt.subplots(1, 2, figsize=(max(7.0, 1.6 * len(labs) + 3), 3.6), sharey=True)
    for ax, col, title in ((axes[0], "plan_ms_median", "per-run median"), (axes[1], "plan_ms_p95", "per-run p95")):
        data = []
        for lab in labs:
            v = np.asarray([r[col] for r in rows if r["label"] == lab and r["plan_calls"] > 0], float)
            data.append(v[np.isfinite(v) & (v > 0)])
        keep = [i for i, d in enumerate(data) if d.size]
        if keep:
            ax.boxplot([data[i] for i in keep], positions=keep, widths=0.5, showfliers=True)
        ax.set_xticks(range(len(labs)), labs, fontsize=8)
        ax.set_yscale("log")
        ax.set_title(f"planning time, {title}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("ms per plan() call")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
