"""Calibration report of predictors: coverage and error per horizon, reliability diagram (PNG + markdown)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from riskplan.scenario.calibration import NOMINAL_1SIGMA, NOMINAL_2SIGMA


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def coverage_figure(summaries: dict[str, dict], dt: float, out: Path) -> Path:
    """Share inside the 1- and 2-sigma ellipses and mean error per horizon, one line per predictor."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, s in summaries.items():
        t = s["horizon"] * dt
        (line,) = axes[0].plot(t, 100 * s["coverage_2sigma"], label=f"{name} 2σ")
        axes[0].plot(t, 100 * s["coverage_1sigma"], ls="--", color=line.get_color(), label=f"{name} 1σ")
        axes[1].plot(t, s["mean_error"], label=name)
    for nominal in (NOMINAL_1SIGMA, NOMINAL_2SIGMA):
        axes[0].axhline(100 * nominal, color="k", lw=0.8, ls=":")
    axes[0].set(xlabel="prediction horizon [s]", ylabel="true positions inside ellipse [%]", ylim=(0, 101),
                title="coverage (dotted: nominal 39.3 % / 86.5 %)")
    axes[1].set(xlabel="prediction horizon [s]", ylabel="mean position error [m]", title="mean error")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def reliability_figure(summaries: dict[str, dict], out: Path) -> Path:
    """Observed overlap frequency against mean predicted collision probability per bin."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4.4))
    ax.plot([0, 1], [0, 1], color="k", lw=0.8, ls=":")
    for name, s in summaries.items():
        rel = [b for b in s["reliability"] if b["count"] > 0]
        ax.plot([b["mean_p"] for b in rel], [b["observed"] for b in rel], marker="o", label=name)
    ax.set(xlabel="predicted trajectory collision probability", ylabel="observed overlap with the true future",
           xlim=(0, 1), ylim=(0, 1), title="reliability of probe risks")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _f(v, d=1):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"


def markdown(summaries: dict[str, dict], dt: float, header: list[str]) -> str:
    """Tables of a calibration run (horizons 0.5 / 1 / 2 / 3 s, reliability bins)."""
    out = list(header)
    picks = [h for h in (5, 10, 20, 30) if h <= len(next(iter(summaries.values()))["horizon"])]
    out += ["## Coverage and error per horizon", "",
            "Share of true future centres inside the 1-sigma / 2-sigma ellipses "
            f"(nominal {100 * NOMINAL_1SIGMA:.1f} % / "
            f"{100 * NOMINAL_2SIGMA:.1f} %) and mean position error [m]:", ""]
    cols = ["predictor", "samples (h=1)"] + [f"{h * dt:g} s: 1σ / 2σ / error" for h in picks]
    out.append("| " + " | ".join(cols) + " |")
    out.append("|" + "---|" * len(cols))
    for name, s in summaries.items():
        cells = [name, str(int(s["count"][0]))]
        for h in picks:
            cells.append(f"{_f(100 * s['coverage_1sigma'][h - 1])} % / {_f(100 * s['coverage_2sigma'][h - 1])} % / "
                         f"{_f(s['mean_error'][h - 1], 2)}")
        out.append("| " + " | ".join(cells) + " |")
    out += ["", "## Reliability of probe collision probabilities", "",
            "Probe = ego-sized box at 0.5 / 1 / 1.5 times the speed of a moving obstacle, along its heading, from "
            "its current centre and 1.75 m beside it (the obstacle itself left out), scored by the planner's "
            "risk model (trajectory collision probability, max over steps and "
            "obstacles) against the predictions; observed = the probe box overlaps a true obstacle box within "
            "3 s. Per bin of predicted probability: probes, mean predicted, observed frequency.", ""]
    names = list(summaries)
    cols = ["bin"] + [f"{n}: count / mean p / observed" for n in names]
    out.append("| " + " | ".join(cols) + " |")
    out.append("|" + "---|" * len(cols))
    bins = summaries[names[0]]["reliability"]
    for j, b in enumerate(bins):
        cells = [f"[{b['lo']:g}, {b['hi']:g}{']' if b['hi'] >= 1 else ')'}"]
        for n in names:
            r = summaries[n]["reliability"][j]
            cells.append(f"{r['count']} / {_f(r['mean_p'], 3)} / {_f(r['observed'], 3)}")
        out.append("| " + " | ".join(cells) + " |")
    out += ["", "Brier score of the probe probabilities: "
            + ", ".join(f"{n} {summaries[n]['brier']:.4f} ({summaries[n]['probes']} probes, "
                        f"{summaries[n]['probe_hits']} overlaps)" for n in names) + ".", ""]
    return "\n".join(out)


def write_calibration(summaries: dict[str, dict], dt: float, out_dir: Path, header: list[str]) -> Path:
    """``OUT/calibration.md``, ``OUT/fig_coverage.png``, ``OUT/fig_reliability.png``; returns the markdown path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cov = coverage_figure(summaries, dt, out_dir / "fig_coverage.png")
    rel = reliability_figure(summaries, out_dir / "fig_reliability.png")
    text = markdown(summaries, dt, header) + f"\n![coverage]({cov.name})\n\n![reliability]({rel.name})\n"
    path = out_dir / "calibration.md"
    path.write_text(text)
    np.savez(out_dir / "calibration.npz", **{f"{n}__{k}": np.asarray(v) for n, s in summaries.items()
                                             for k, v in s.items() if k in ("horizon", "coverage_1sigma",
                                                                            "coverage_2sigma", "mean_error",
                                                                            "count")})
    return path
