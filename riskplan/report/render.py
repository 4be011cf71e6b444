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


def _goal_polygons(scenario) -> list[np.ndarray]:
    """Vertices (n, 2) [m] of each goal position shape of the planning problem (may be empty)."""
    judge = scenario.judge
    pset = getattr(judge, "planning_problem_set", None)
    if pset is None:
        return []
    pp = pset.planning_problem_dict.get(getattr(judge, "planning_problem_id", None))
    if pp is None:
        return []
    out = []
    for st in pp.goal.state_list:
        pos = getattr(st, "position", None)
        if pos is None:
            continue
        for sh in getattr(pos, "shapes", [pos]):
            geom = sh.shapely_object
            if hasattr(geom, "exterior"):
                out.append(np.asarray(geom.exterior.coords))
    return out


def _status_at(result, k: int) -> str:
    """What was known at step ``k``: the final outcome only on the last frame."""
    if k >= result.steps:
        return f"{result.outcome}: {result.detail}"
    return "driving"


def render_run(scenario, result, out: str, predictor=None, every: int = 1, fps: int = 10,
               view: float = 40.0, candidates: dict | None = None) -> None:
    """Write an animation of ``result`` (a RunResult of ``scenario``) to ``out`` (.gif or .mp4).

    Each frame: the map and obstacles at that step (commonroad renderer), the goal region, 2-sigma
    ellipses of the predictions every 5 steps of the horizon, the ego footprint, the driven path,
    the plan of the last cycle with the planner's status of that cycle (its chosen candidate's
    collision probability), the time in seconds and the run's status at that frame; a legend.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from riskplan.scenario.commonroad_io import draw_map
    from riskplan.scenario.prediction import build_predictor

    predictor = predictor or build_predictor("ground-truth")
    p = BMW_320I
    fig, ax = plt.subplots(figsize=(8, 6))
    steps = list(range(0, result.steps + 1, every))
    if steps[-1] != result.steps:
        steps.append(result.steps)
    plan_steps = result.plan_steps if result.plan_steps is not None else np.zeros(0, int)
    goals = _goal_polygons(scenario)
    candidates = candidates or {}
    from matplotlib import cm
    from matplotlib.colors import LogNorm

    norm = LogNorm(vmin=1e-6, vmax=1.0)
    cmap = plt.get_cmap("plasma")
    if candidates:
        fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.03, pad=0.02,
                     label="candidate collision probability")
    handles = [Patch(facecolor="tab:green", alpha=0.3, label="goal region"),
               Patch(facecolor="tab:orange", label="ego"),
               Line2D([], [], color="k", lw=1, label="driven"),
               Line2D([], [], color="tab:orange", lw=2, label="chosen plan (3 s)"),
               Line2D([], [], color="tab:blue", lw=0.8, label="prediction 2-sigma")]
    if candidates:
        handles.append(Line2D([], [], color=cmap(0.5), lw=0.6, label="sampled candidates"))

    def frame(k: int) -> None:
        ax.clear()
        draw_map(ax, scenario, k)
        for g in goals:
            ax.fill(g[:, 0], g[:, 1], color="tab:green", alpha=0.3, zorder=25)
        st = result.states[k]
        pred = predictor.predict(scenario.obstacles, k, 30, scenario.dt)
        for j in range(pred.n_obstacles):
            for t in range(0, pred.n_steps, 5):
                if pred.valid[j, t]:
                    _ellipse(ax, pred.xy[j, t], pred.cov[j, t], color="tab:blue", lw=0.8, alpha=0.7, zorder=30)
        status = ""
        if result.plans is not None and len(plan_steps):
            idx = int(np.searchsorted(plan_steps, k, side="right") - 1)
            if idx >= 0 and int(plan_steps[idx]) in candidates:
                c_states, c_prob = candidates[int(plan_steps[idx])]
                for cs, cp in zip(c_states, c_prob, strict=True):
                    ax.plot(cs[:, 0], cs[:, 1], "-", lw=0.6, alpha=0.8, zorder=35,
                            color=cmap(norm(min(max(float(cp), 1e-6), 1.0))))
            if idx >= 0:
                plan = result.plans[idx]
                ax.plot(plan[:, 0], plan[:, 1], "-", color="tab:orange", lw=2, zorder=40)
                if idx < len(result.statuses):
                    status = result.statuses[idx]
        ax.plot(result.states[: k + 1, 0], result.states[: k + 1, 1], "-", color="k", lw=1, zorder=39)
        center = st[:2] + p.rear_axle_to_center * np.array([np.cos(st[4]), np.sin(st[4])])
        box = rectangle_vertices(center, st[4], np.array(p.size))
        ax.fill(box[:, 0], box[:, 1], color="tab:orange", alpha=0.9, zorder=41)
        ax.set_xlim(center[0] - view, center[0] + view)
        ax.set_ylim(center[1] - 0.75 * view, center[1] + 0.75 * view)
        ax.set_aspect("equal")
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)
        ax.set_title(f"{result.scenario}  {result.planner}  t = {k * result.dt:.1f} s  v = {st[2]:.1f} m/s\n"
                     f"status: {_status_at(result, k)}" + (f"   plan: {status[:60]}" if status else ""), fontsize=8)

    anim = FuncAnimation(fig, frame, frames=steps, interval=1000 / fps)
    try:
        if str(out).lower().endswith(".mp4"):
            import imageio_ffmpeg
            from matplotlib.animation import FFMpegWriter

            matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
            anim.save(out, writer=FFMpegWriter(fps=fps))
        else:
            anim.save(out, writer=PillowWriter(fps=fps))
    finally:
        plt.close(fig)
