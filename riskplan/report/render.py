"""Animation of a closed-loop run: road, obstacles, prediction uncertainty, ego, planned path."""

from __future__ import annotations

import numpy as np

from riskplan.geometry import rectangle_vertices
from riskplan.vehicle.params import BMW_320I


def _ellipse(ax, mean, cov, n_sigma: float = 2.0, **kw) -> None:
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    w, h = 2 * n_sigma * np.sqrt(np.maximum(vals[::-1], 0.0))
    ax.add_patch(Ellipse(mean, w, h, angle=angle, fill=False, **kw))


def render_run(scenario, result, out: str, predictor=None, every: int = 1, fps: int = 10,
               view: float = 40.0) -> None:
    """Write an animated GIF of ``result`` (a RunResult of ``scenario``) to ``out``.

    Each frame: the map and obstacles at that step (commonroad renderer), 2-sigma ellipses of the
    predictions every 5 steps of the horizon, the ego footprint, the plan of the last cycle.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from riskplan.scenario.commonroad_io import draw_map
    from riskplan.scenario.prediction import build_predictor

    predictor = predictor or build_predictor("ground-truth")
    p = BMW_320I
    fig, ax = plt.subplots(figsize=(8, 6))
    steps = list(range(0, result.steps + 1, every))
    plan_steps = result.plan_steps if result.plan_steps is not None else np.zeros(0, int)

    def frame(k: int) -> None:
        ax.clear()
        draw_map(ax, scenario, k)
        st = result.states[k]
        pred = predictor.predict(scenario.obstacles, k, 30, scenario.dt)
        for j in range(pred.n_obstacles):
            for t in range(0, pred.n_steps, 5):
                if pred.valid[j, t]:
                    _ellipse(ax, pred.xy[j, t], pred.cov[j, t], color="tab:blue", lw=0.8, alpha=0.7, zorder=30)
        if result.plans is not None and len(plan_steps):
            idx = int(np.searchsorted(plan_steps, k, side="right") - 1)
            if idx >= 0:
                plan = result.plans[idx]
                ax.plot(plan[:, 0], plan[:, 1], "-", color="tab:orange", lw=2, zorder=40, label="plan")
        ax.plot(result.states[: k + 1, 0], result.states[: k + 1, 1], "-", color="k", lw=1, zorder=39,
                label="driven")
        center = st[:2] + p.rear_axle_to_center * np.array([np.cos(st[4]), np.sin(st[4])])
        box = rectangle_vertices(center, st[4], np.array(p.size))
        ax.fill(box[:, 0], box[:, 1], color="tab:orange", alpha=0.9, zorder=41)
        ax.set_xlim(center[0] - view, center[0] + view)
        ax.set_ylim(center[1] - 0.75 * view, center[1] + 0.75 * view)
        ax.set_aspect("equal")
        ax.set_title(f"{result.scenario}  {result.planner}  step {k}  v = {st[2]:.1f} m/s  "
                     f"[{result.outcome}]", fontsize=9)

    anim = FuncAnimation(fig, frame, frames=steps, interval=1000 / fps)
    anim.save(out, writer=PillowWriter(fps=fps))
    plt.close(fig)
