"""CommonRoad adapter: the only module that imports commonroad (io, drivability checker, route
planner, clcs). It turns a CommonRoad XML file into the project's own :class:`Scenario`.
"""

from __future__ import annotations

import logging
import math
import os
import warnings
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from riskplan.scenario.model import Goal, ObstacleSet, Scenario, ScenarioError
from riskplan.scenario.road import RoadModel, lateral_clearance, resample_polyline
from riskplan.vehicle.params import BMW_320I, VehicleParams

SUPPORTED_FORMATS = ("2018a", "2018b", "2020a")


@dataclass(frozen=True)
class RoadConfig:
    """How the road model is built.

    Attributes
    ----------
    spacing : resampling step of the reference path [m]
    extend_back, extend_front : straight extensions of the path before its start / after its end [m]
        so that projections near the ends stay well defined
    a_lat_ref : lateral acceleration used to slow the reference velocity in curves [m/s^2]
    v_default : reference velocity when neither a speed limit, a goal velocity nor a goal
        position with a time interval defines one [m/s]
    max_lateral : longest lateral clearance reported to the planner [m]
    goal_route_tolerance : a route that passes farther than this from the goal region counts as
        no route [m]
    recentre_above : a scenario whose map or ego start lies farther than this from the origin [m] is
        translated to start near it (:func:`_recentre`; UTM-sized maps, ~7e5 m, are left as they are)
    time_limit_factor : a run ends with ``time_limit`` after this factor x the goal's latest step
        (paper Fig. "Aggregated success rate"; Frenetix's handler uses 1.7)
    """

    spacing: float = 0.5
    extend_back: float = 20.0
    extend_front: float = 100.0
    a_lat_ref: float = 2.0
    v_default: float = 10.0
    time_limit_factor: float = 1.7
    goal_route_tolerance: float = 5.0
    max_lateral: float = 15.0
    recentre_above: float = 1e6


def _check_file(path: str) -> None:
    if not os.path.exists(path):
        raise ScenarioError(f"{path}: no such file")
    if os.path.isdir(path):
        raise ScenarioError(f"{path}: is a directory, expected a CommonRoad XML file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{path}: not a valid XML file ({exc})") from None
    if root.tag != "commonRoad":
        raise ScenarioError(f"{path}: not a CommonRoad file (root element <{root.tag}>)")
    version = root.attrib.get("commonRoadVersion")
    if version not in SUPPORTED_FORMATS:
        raise ScenarioError(f"{path}: unsupported CommonRoad format version {version!r} "
                            f"(supported: {', '.join(SUPPORTED_FORMATS)})")


def _shape_size(shape) -> tuple[float, float]:
    from commonroad.geometry.shape import Circle, Rectangle

    if isinstance(shape, Rectangle):
        return float(shape.length), float(shape.width)
    if isinstance(shape, Circle):
        return 2.0 * float(shape.radius), 2.0 * float(shape.radius)
    poly = shape.shapely_object.minimum_rotated_rectangle
    xy = np.asarray(poly.exterior.coords)[:4]
    e = np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), axis=1)
    return float(max(e[0], e[1])), float(min(e[0], e[1]))


def _obstacles(cr_scenario, n_steps: int) -> ObstacleSet:
    obstacles = list(cr_scenario.dynamic_obstacles) + list(cr_scenario.static_obstacles)
    m = len(obstacles)
    ids = np.zeros(m, int)
    size = np.zeros((m, 2))
    xy = np.zeros((m, n_steps, 2))
    heading = np.zeros((m, n_steps))
    velocity = np.zeros((m, n_steps))
    valid = np.zeros((m, n_steps), bool)
    static = np.zeros(m, bool)
    for i, obs in enumerate(obstacles):
        ids[i] = obs.obstacle_id
        size[i] = _shape_size(obs.obstacle_shape)
        init = obs.initial_state
        states = [init]
        traj = getattr(getattr(obs, "prediction", None), "trajectory", None)
        if traj is not None:
            states += list(traj.state_list)
        static[i] = traj is None
        for st in states:
            k = int(st.time_step)
            if 0 <= k < n_steps:
                xy[i, k] = st.position
                heading[i, k] = getattr(st, "orientation", 0.0)
                velocity[i, k] = getattr(st, "velocity", 0.0) or 0.0
                valid[i, k] = True
        if static[i]:
            xy[i] = init.position
            heading[i] = getattr(init, "orientation", 0.0)
            valid[i] = True
    kinds = tuple(str(getattr(obs.obstacle_type, "value", obs.obstacle_type)) for obs in obstacles)
    return ObstacleSet(ids, size, xy, heading, velocity, valid, static, kinds)


def _goal(planning_problem) -> Goal:
    states = planning_problem.goal.state_list
    t_min = min(int(s.time_step.start) for s in states)
    t_max = max(int(s.time_step.end) for s in states)
    centers = []
    for s in states:
        pos = getattr(s, "position", None)
        if pos is not None:
            shapes = getattr(pos, "shapes", [pos])
            centers += [np.asarray(sh.shapely_object.centroid.coords[0]) for sh in shapes]
    center = np.mean(centers, axis=0) if centers else None
    vel = [(float(s.velocity.start), float(s.velocity.end)) for s in states if hasattr(s, "velocity")]
    ori = [(float(s.orientation.start), float(s.orientation.end)) for s in states
           if hasattr(s, "orientation")]
    return Goal(t_min, t_max, center, vel[0] if vel else None, ori[0] if ori else None)


def _adjacency_loops(net) -> bool:
    """True if walking left/right neighbours (as the checker's lane sections do) can cycle."""
    for start in net.lanelets:
        for first in (True, False):
            seen = set()
            cur, direction = start, first
            while True:
                key = (cur.lanelet_id, direction)
                if key in seen:
                    return True
                seen.add(key)
                nxt = cur.adj_right if direction else cur.adj_left
                if nxt is None:
                    break
                same = cur.adj_right_same_direction if direction else cur.adj_left_same_direction
                direction = direction == same
                cur = net.find_lanelet_by_id(nxt)
                if cur is None:
                    break
    return False


def _contour_rectangles(net, width: float = 1e-5):
    """Thin oriented rectangles on every contour segment of the lanelet union (the construction
    of the checker's ``obb_rectangles`` method), as a pycrcc ShapeGroup."""
    import commonroad_dc.pycrcc as pycrcc
    import shapely
    from shapely.ops import unary_union

    union = unary_union([shapely.make_valid(ll.polygon.shapely_object).buffer(1e-3) for ll in net.lanelets])
    group = pycrcc.ShapeGroup()
    polys = getattr(union, "geoms", [union])
    for poly in polys:
        if poly.geom_type != "Polygon":
            continue
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords)
            for a, b in zip(xy[:-1], xy[1:], strict=True):
                length = float(np.linalg.norm(b - a))
                if length < 1e-9:
                    continue
                c = 0.5 * (a + b)
                ang = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
                group.add_shape(pycrcc.RectOBB(0.5 * length, 0.5 * width, ang, float(c[0]), float(c[1])))
    return group


DRIVABLE_TOLERANCE = 0.05
"""Each lanelet polygon is grown by this much [m] before the union of the drivable area, so that
seams between adjacent lanelets (float gaps) do not count as off-road."""


class DrivableArea:
    """The union of the lanelet polygons (prepared): the ego footprint must lie inside it.

    The checker's ``obb_rectangles`` boundary leaves out the ends of dead-end lanes and unlinked
    lanelet joins, so a pose driven past such an end, or fully off the road, touches none of its
    rectangles; containment in the union closes that gap.
    """

    def __init__(self, lanelet_network, tol: float = DRIVABLE_TOLERANCE) -> None:
        import shapely
        from shapely.ops import unary_union

        polys = [shapely.make_valid(ll.polygon.shapely_object).buffer(tol) for ll in lanelet_network.lanelets]
        self.area = unary_union(polys) if polys else shapely.Polygon()
        shapely.prepare(self.area)

    def contains_box(self, center_xy, heading: float, length: float, width: float) -> bool:
        """True if the box (centre [m], heading [rad], length x width [m]) lies inside the area."""
        import shapely

        c, s = math.cos(heading), math.sin(heading)
        hl, hw = 0.5 * length, 0.5 * width
        x, y = float(center_xy[0]), float(center_xy[1])
        corners = [(x + c * a - s * b, y + s * a + c * b) for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
        return bool(self.area.contains(shapely.Polygon(corners)))


class RoadBoundary:
    """The map's road boundary as the drivability checker builds it (``obb_rectangles``), for the
    judge and for planners that check their trajectories against the real boundary; the judge also
    requires the footprint to lie inside the drivable area (:class:`DrivableArea`)."""

    def __init__(self, cr_scenario, params: VehicleParams = BMW_320I) -> None:
        from commonroad_dc.boundary.boundary import create_road_boundary_obstacle

        self.note = ""
        if _adjacency_loops(cr_scenario.lanelet_network):
            # the checker's lane-section walk never ends on cyclic adjacencies (e.g.
            # ZAM_Tutorial-1_2_T-1): build the same contour rectangles from a shapely union
            self.shapes = _contour_rectangles(cr_scenario.lanelet_network)
            self.note = "road boundary built from the lanelet union (cyclic lanelet adjacency)"
        else:
            _, self.shapes = create_road_boundary_obstacle(cr_scenario, method="obb_rectangles")
        self._params = params
        self.drivable = DrivableArea(cr_scenario.lanelet_network)

    def on_road(self, center_xy, heading: float) -> bool:
        """True if the ego box at a centre [m] and heading [rad] lies inside the drivable area."""
        p = self._params
        return self.drivable.contains_box(center_xy, float(heading), p.length, p.width)

    def rect(self, center_xy, heading):
        """The ego box at a centre position [m] and heading [rad] as a pycrcc RectOBB."""
        import commonroad_dc.pycrcc as pycrcc

        p = self._params
        return pycrcc.RectOBB(p.length / 2, p.width / 2, float(heading), float(center_xy[0]),
                              float(center_xy[1]))

    def first_collision(self, center_xy: np.ndarray, heading: np.ndarray) -> int:
        """Index of the first pose (centres (N, 2) [m], headings (N,) [rad]) whose ego box touches
        the boundary, or -1."""
        for k in range(len(heading)):
            if self.shapes.collide(self.rect(center_xy[k], heading[k])):
                return k
        return -1


class CommonRoadJudge:
    """Judge hooks backed by the drivability checker and the planning problem's goal."""

    def __init__(self, cr_scenario, planning_problem, params: VehicleParams = BMW_320I,
                 boundary: RoadBoundary | None = None, planning_problem_set=None) -> None:
        from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import (
            create_collision_checker,
        )

        self.cr_scenario = cr_scenario  # kept for drawing (draw_map)
        self._cc = create_collision_checker(cr_scenario)
        self.boundary = boundary if boundary is not None else RoadBoundary(cr_scenario, params)
        self._goal = planning_problem.goal
        self.planning_problem_id = int(planning_problem.planning_problem_id)
        if planning_problem_set is None:
            from commonroad.planning.planning_problem import PlanningProblemSet

            planning_problem_set = PlanningProblemSet([planning_problem])
        self.planning_problem_set = planning_problem_set  # for the official solution check
        self._params = params
        self._slices: dict[int, object] = {}

    def collision(self, center_xy: np.ndarray, heading: float, time_step: int) -> str | None:
        rect = self.boundary.rect(center_xy, heading)
        if self.boundary.shapes.collide(rect):
            return "road boundary"
        if not self.boundary.on_road(center_xy, heading):  # past a dead end / fully off the road
            return "road boundary (off the drivable area)"
        if time_step not in self._slices:
            self._slices[time_step] = self._cc.time_slice(int(time_step))
        if self._slices[time_step].collide(rect):
            return "obstacle"
        return None

    def goal_reached(self, center_xy: np.ndarray, velocity: float, heading: float, time_step: int,
                     ignore_time: bool = False) -> bool:
        from commonroad.scenario.state import CustomState

        if ignore_time:
            time_step = int(self._goal.state_list[0].time_step.start)
        state = CustomState(position=np.asarray(center_xy, float), velocity=float(velocity),
                            orientation=float(heading), time_step=int(time_step))
        return bool(self._goal.is_reached(state))

    def feasible(self, states: np.ndarray, dt: float, controls: np.ndarray | None = None) -> tuple[bool, str]:
        """Whether the driven trajectory is feasible for CommonRoad's KS model of the BMW 320i.

        Parameters
        ----------
        states : (N + 1, 5) driven states [x, y, v, delta, psi] (rear axle) [m, m, m/s, rad, rad]
        dt : time step [s]
        controls : optional (N, 2) inputs [a, v_delta] that drove each transition [m/s^2, rad/s]

        Returns
        -------
        (feasible, detail)

        Notes
        -----
        A transition is feasible when an input inside the checker's bounds (and friction circle)
        reproduces it within the checker's tolerances (commonroad_dc's ``state_transition_feasibility``
        and ``position_orientation_feasibility_criteria``). Where ``controls`` are given, the recorded
        input is tried first with the checker's own forward simulation and criteria: if it passes, an
        admissible input exists and the checker's SLSQP reconstruction (about 0.17 s a transition,
        half a benchmark row's time) is skipped; only transitions it does not explain go to the
        reconstruction. Without ``controls`` every transition is reconstructed, as
        ``trajectory_feasibility`` does.
        """
        from commonroad.common.solution import VehicleType as CRVehicleType
        from commonroad.scenario.state import KSState
        from commonroad_dc.feasibility.feasibility_checker import (
            position_orientation_feasibility_criteria,
            state_transition_feasibility,
        )
        from commonroad_dc.feasibility.vehicle_dynamics import VehicleDynamics

        if len(states) < 2:
            return True, "fewer than two states"
        b = self._params.rear_axle_to_center
        ks = [KSState(position=np.array([s[0] + b * math.cos(s[4]), s[1] + b * math.sin(s[4])]),
                      steering_angle=float(s[3]), velocity=float(s[2]), orientation=float(s[4]),
                      time_step=k) for k, s in enumerate(states)]
        dyn = VehicleDynamics.KS(CRVehicleType.BMW_320i)
        use_controls = controls is not None and len(controls) == len(states) - 1
        try:
            xs = [dyn.state_to_array(s)[0] for s in ks] if use_controls else None
            for k in range(len(ks) - 1):
                if use_controls and np.all(np.isfinite(controls[k])):
                    u = np.array([controls[k][1], controls[k][0]], dtype=float)  # KS input: [v_delta, a]
                    x1_sim = dyn.forward_simulation(xs[k], u, dt, throw=False)
                    if x1_sim is not None and position_orientation_feasibility_criteria(xs[k + 1], x1_sim, dyn):
                        continue
                ok, _ = state_transition_feasibility(ks[k], ks[k + 1], dyn, dt)
                if not ok:
                    return False, f"infeasible transition at step {k}"
        except Exception as exc:  # the checker raises on states it cannot reconstruct
            return False, f"checker error: {type(exc).__name__}"
        return True, "feasible"


def load_scenario(source, params: VehicleParams = BMW_320I, config: RoadConfig = RoadConfig(),
                  planning_problem=None) -> Scenario:
    """Load a CommonRoad scenario into a :class:`Scenario`, from a file or from objects in memory.

    Parameters
    ----------
    source : path of a CommonRoad XML file, or an in-memory ``commonroad.scenario.scenario.Scenario``
    params : ego vehicle parameters
    config : road model settings
    planning_problem : with an in-memory scenario: a ``PlanningProblem`` or a ``PlanningProblemSet``
        (its first problem is planned); ignored for a file (its first planning problem is used)

    Raises
    ------
    ScenarioError with one clear line for a missing file, a file that is not XML or not
    CommonRoad, an unsupported format version, no planning problem, no route to the goal or a
    non-finite initial state. An object that is neither a path nor a CommonRoad scenario is named
    by its type only.
    """
    pset = None
    if isinstance(source, str | os.PathLike):
        path = str(source)
        _check_file(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from commonroad.common.file_reader import CommonRoadFileReader

            try:
                cr_scenario, pset = CommonRoadFileReader(path).open()
            except Exception as exc:
                raise ScenarioError(f"{path}: cannot read the CommonRoad scenario ({_clean(exc)})") from None
        pps = list(pset.planning_problem_dict.values())
    else:
        from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
        from commonroad.scenario.scenario import Scenario as CRScenario

        if not isinstance(source, CRScenario):
            raise ScenarioError(f"expected a CommonRoad XML path or a commonroad Scenario, got a "
                                f"{type(source).__name__}")
        import copy

        cr_scenario = copy.deepcopy(source)  # ego copies are removed below: never from the caller's object
        path = f"<scenario {cr_scenario.scenario_id}>"
        if isinstance(planning_problem, PlanningProblemSet):
            pset = copy.deepcopy(planning_problem)  # re-centring translates it: never the caller's
            pps = list(pset.planning_problem_dict.values())
        elif isinstance(planning_problem, PlanningProblem):
            pset = PlanningProblemSet([copy.deepcopy(planning_problem)])
            pps = list(pset.planning_problem_dict.values())
        elif planning_problem is None:
            pps = []
        else:
            raise ScenarioError(f"{path}: planning_problem must be a PlanningProblem or PlanningProblemSet, "
                                f"got a {type(planning_problem).__name__}")
    if not pps:
        raise ScenarioError(f"{path}: the file has no planning problem" if pset is not None or
                            not path.startswith("<") else f"{path}: no planning problem given")
    pp = pps[0]
    origin, recentre_note = _recentre(cr_scenario, pset, pp, config, path)
    init = pp.initial_state
    try:
        init_vals = [float(init.position[0]), float(init.position[1]), float(init.velocity),
                     float(getattr(init, "steering_angle", 0.0) or 0.0), float(init.orientation)]
    except (AttributeError, TypeError) as exc:
        raise ScenarioError(f"{path}: incomplete initial state ({exc})") from None
    if not np.all(np.isfinite(init_vals)):
        raise ScenarioError(f"{path}: the initial state contains NaN or inf: {init_vals}")
    dt = float(cr_scenario.dt)
    notes = _drop_ego_copies(cr_scenario, init, params)
    goal = _goal(pp)
    max_steps = int(math.ceil(config.time_limit_factor * max(goal.time_max, 1)))
    with _quiet_route_planner() as said:
        road = _road(cr_scenario, pp, goal, params, config, path)
    notes.extend(f"route planner: {m}" for m in dict.fromkeys(said) if m != "debug figure")
    road.grid_index().coarse()  # the projection grids are built at load time, not in the first planning cycle
    obstacles = _obstacles(cr_scenario, max_steps + 64)
    b = params.rear_axle_to_center
    th = init_vals[4]
    ego = np.array([init_vals[0] - b * math.cos(th), init_vals[1] - b * math.sin(th),
                    init_vals[2], init_vals[3], th])
    boundary = RoadBoundary(cr_scenario, params)
    judge = CommonRoadJudge(cr_scenario, pp, params, boundary, pset)
    judge.original_scenario = None if isinstance(source, str | os.PathLike) else source
    if boundary.note:
        notes.append(boundary.note)
    if recentre_note:
        notes.insert(0, recentre_note)
    return Scenario(str(cr_scenario.scenario_id), path, dt, ego, goal, road, obstacles, judge, max_steps,
                    tuple(notes), boundary, origin)


def _clean(exc: BaseException) -> str:
    """``Type: message`` of an exception without Python object addresses (``<X object at 0x7f...>``)."""
    import re

    text = (str(exc).strip().splitlines() or [""])[0]
    text = re.sub(r"<([\w.]+) object at 0x[0-9a-fA-F]+>", r"\1", text)
    text = re.sub(r" at 0x[0-9a-fA-F]+", "", text)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _recentre(cr_scenario, problems, pp, config: RoadConfig, path: str) -> tuple[np.ndarray, str]:
    """Translate the whole scenario (lanelets, obstacles, planning problems, goals) so that the
    ego starts near the origin when its coordinates are beyond ``config.recentre_above``.

    Far from the origin float64 loses the precision the planners need (at 1e12 m one ulp is
    1.2e-4 m: MPC refinements fail and driven trajectories become infeasible). Returns the origin
    (2,) [m] that was subtracted (global = local + origin) and a note, or zeros and "".
    """
    try:
        p0 = np.asarray(pp.initial_state.position, dtype=float).reshape(2)
    except (AttributeError, TypeError, ValueError):
        return np.zeros(2), ""  # reported by the initial-state check
    verts = [ll.center_vertices for ll in cr_scenario.lanelet_network.lanelets]
    extent = max([float(np.abs(p0).max())] + [float(np.abs(v).max()) for v in verts if len(v)])
    if not np.isfinite(extent):
        raise ScenarioError(f"{path}: the map contains NaN or inf coordinates")
    if extent <= config.recentre_above:
        return np.zeros(2), ""
    if np.abs(p0).max() > 1e15:
        raise ScenarioError(f"{path}: coordinates around {np.abs(p0).max():.0e} m are beyond float precision "
                            "(more than 1e15 m from the origin)")
    origin = np.round(p0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cr_scenario.translate_rotate(-origin, 0.0)
        problems.translate_rotate(-origin, 0.0)
        net = cr_scenario.lanelet_network
        if hasattr(net, "_buffered_polygons") and hasattr(net, "_create_strtree"):
            # commonroad-io keeps the untranslated polygons in its lanelet search tree: rebuild it
            # the way add_lanelet fills it
            net._buffered_polygons = {ll.lanelet_id: ll.polygon.shapely_object for ll in net.lanelets}
            net._create_strtree()
    return origin, (f"re-centred: coordinates around {extent:.0e} m moved by ({-origin[0]:.0f}, {-origin[1]:.0f}) m "
                    "for float precision; positions are relative to that origin")


def _drop_ego_copies(cr_scenario, init, params: VehicleParams) -> list[str]:
    """Remove obstacles that are a recorded copy of the ego (same pose at the initial step).

    Some scenarios (e.g. ZAM_Augmentation-1_1_T-1) contain the ego vehicle itself as an obstacle;
    left in, every run would collide at step 0.
    """
    notes = []
    for obs in list(cr_scenario.dynamic_obstacles):
        st = obs.initial_state
        if int(st.time_step) != int(init.time_step):
            continue
        dist = float(np.linalg.norm(np.asarray(st.position) - np.asarray(init.position)))
        dth = abs((float(getattr(st, "orientation", 0.0)) - float(init.orientation) + math.pi)
                  % (2 * math.pi) - math.pi)
        if dist < 0.5 * params.width and dth < 0.2:
            cr_scenario.remove_obstacle(obs)
            notes.append(f"obstacle {obs.obstacle_id} removed: a copy of the ego at its initial pose")
    return notes


def _goal_shapes(planning_problem):
    """Union of the goal position shapes (shapely), or None when the goal has no position."""
    from shapely.ops import unary_union

    shapes = []
    for st in planning_problem.goal.state_list:
        pos = getattr(st, "position", None)
        if pos is not None:
            shapes += [sh.shapely_object for sh in getattr(pos, "shapes", [pos])]
    return unary_union(shapes) if shapes else None


def _corridor(net, route_ids: list[int]) -> set[int]:
    """Route lanelets plus all lanelets reachable from them by left/right adjacency."""
    out: set[int] = set()
    todo = list(route_ids)
    while todo:
        lid = todo.pop()
        if lid in out:
            continue
        ll = net.find_lanelet_by_id(lid)
        if ll is None:
            continue
        out.add(lid)
        for nb in (ll.adj_left, ll.adj_right):
            if nb is not None and nb not in out:
                todo.append(nb)
    return out


class _Collect(logging.Handler):
    """Keeps the messages of loggers without a handler of their own (in place of logging.lastResort)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@contextmanager
def _quiet_route_planner():
    """The route planner as a library call: no figures, no stderr.

    commonroad-route-planner draws a matplotlib figure of every candidate route when none is well
    oriented (``debug_visualize``: about 1 s a scenario, and the figure is never closed, so a worker
    that loads many such scenarios keeps them all), and its loggers have no handlers, so Python's
    last-resort handler prints their warnings on stderr (a benchmark's progress output then carries
    them without the scenario's name). Within this context nothing is drawn and such messages are
    collected in the list the context yields (as ``"debug figure"`` for a figure it would have drawn),
    for the scenario's notes.
    """
    import commonroad_route_planner.reference_path_planner as rpp

    collect = _Collect()
    saved_draw, saved_last = rpp.debug_visualize, logging.lastResort
    rpp.debug_visualize = lambda *args, **kwargs: collect.messages.append("debug figure")
    logging.lastResort = collect
    try:
        yield collect.messages
    finally:
        rpp.debug_visualize, logging.lastResort = saved_draw, saved_last


def _road(cr_scenario, pp, goal: Goal, params: VehicleParams, cfg: RoadConfig, path: str) -> RoadModel:
    import shapely
    from shapely.ops import unary_union

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from commonroad_route_planner.fast_api.fast_api import (
            generate_reference_path_from_lanelet_network_and_planning_problem,
        )

        try:
            ref = generate_reference_path_from_lanelet_network_and_planning_problem(
                cr_scenario.lanelet_network, pp)
            raw = np.asarray(ref.reference_path, dtype=float)
            route_ids = list(getattr(ref, "lanelet_ids", []) or [])
        except Exception as exc:
            raise ScenarioError(f"{path}: no route to the goal ({_clean(exc)})") from None
    if raw.ndim != 2 or len(raw) < 2:
        raise ScenarioError(f"{path}: no route to the goal (empty reference path)")
    goal_shapes = _goal_shapes(pp)
    if goal_shapes is not None:
        gap = float(shapely.LineString(raw).distance(goal_shapes))
        if gap > cfg.goal_route_tolerance:
            raise ScenarioError(f"{path}: no route to the goal (the best route passes {gap:.0f} m from the "
                                "goal region)")
    try:
        from commonroad_clcs.clcs import CurvilinearCoordinateSystem
        from commonroad_clcs.config import CLCSParams

        smooth = np.asarray(CurvilinearCoordinateSystem(raw, CLCSParams()).ref_path, dtype=float)
    except Exception:  # very short or degenerate paths: keep the route planner's polyline
        smooth = raw
    xy = resample_polyline(smooth, cfg.spacing)
    t0 = xy[1] - xy[0]
    t1 = xy[-1] - xy[-2]
    t0 /= np.linalg.norm(t0)
    t1 /= np.linalg.norm(t1)
    back = xy[0] - t0 * np.arange(cfg.extend_back, 0, -cfg.spacing)[:, None]
    front = xy[-1] + t1 * np.arange(cfg.spacing, cfg.extend_front + cfg.spacing, cfg.spacing)[:, None]
    xy = np.vstack([back, xy, front])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    s = np.linspace(0.0, s[-1], len(s))  # uniform by construction up to round-off
    theta = np.unwrap(np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])))
    kappa = np.gradient(theta, s)
    kernel = np.ones(9) / 9.0
    kappa = np.convolve(np.pad(kappa, 4, mode="edge"), kernel, mode="valid")

    # lateral bounds from the road along the route: the route's lanelets and every lanelet
    # beside them (left/right neighbours, either direction); crossing roads in intersections are
    # not part of it (with all lanelets the normal rays ran tens of metres along them)
    net = cr_scenario.lanelet_network
    corridor = _corridor(net, route_ids) if route_ids else {ll.lanelet_id for ll in net.lanelets}
    polys = [net.find_lanelet_by_id(i).polygon.shapely_object for i in corridor]
    drivable = unary_union([shapely.make_valid(p).buffer(0.01) for p in polys] or [shapely.Point(0, 0).buffer(0)])
    d_left, d_right = lateral_clearance(xy, theta, drivable, max_dist=cfg.max_lateral)

    # Reference velocity: speed limits of the lanelets where the map has them, else the goal's
    # velocity interval, else the average speed that reaches the goal in the middle of its time
    # interval; slowed in curves to a_lat_ref. (The paper uses commonroad-global-planner.)
    from commonroad.scenario.traffic_sign_interpreter import TrafficSignInterpreter

    limit = np.full(len(s), np.inf)
    try:
        interp = TrafficSignInterpreter(cr_scenario.scenario_id.country_id, cr_scenario.lanelet_network)
        coarse = np.arange(0, len(s), 4)
        hits = cr_scenario.lanelet_network.find_lanelet_by_position(list(xy[coarse]))
        lim_c = np.full(len(coarse), np.inf)
        for j, ids in enumerate(hits):
            vals = [interp.speed_limit(frozenset([i])) for i in ids]
            vals = [v for v in vals if v is not None]
            if vals:
                lim_c[j] = min(vals)
        limit = np.interp(s, s[coarse], np.where(np.isfinite(lim_c), lim_c, 1e3))
        limit[limit >= 1e3 - 1e-6] = np.inf
    except Exception:
        pass
    road0 = RoadModel(s, xy, theta, kappa, d_left, d_right, np.zeros_like(s), s[-1])
    s_start = float(road0.project(np.array([pp.initial_state.position]))[0][0])
    if goal.center is not None:
        s_goal = float(road0.project(goal.center[None])[0][0])
    else:
        s_goal = float(s[-1] - cfg.extend_front)
    t_mid = max(0.5 * (goal.time_min + goal.time_max) * float(cr_scenario.dt), 1.0)
    if goal.center is not None and s_goal > s_start:
        v_base = (s_goal - s_start) / t_mid
    else:
        v_base = float(pp.initial_state.velocity) if pp.initial_state.velocity > 1.0 else cfg.v_default
    if goal.velocity is not None:
        v_base = float(np.clip(v_base, goal.velocity[0], goal.velocity[1]))
    v_cap = np.minimum(limit, np.sqrt(cfg.a_lat_ref / np.maximum(np.abs(kappa), 1e-6)))
    v_cap = np.clip(v_cap, 0.0, params.v_max)
    v_ref = np.minimum(v_base, v_cap)
    return RoadModel(s, xy, theta, kappa, d_left, d_right, v_ref, s_goal, v_cap)


def draw_map(ax, scenario: Scenario, time_step: int) -> None:
    """Draw the lanelet network and the obstacles at ``time_step`` with commonroad's MPRenderer."""
    from commonroad.visualization.draw_params import MPDrawParams
    from commonroad.visualization.mp_renderer import MPRenderer

    cr = getattr(scenario.judge, "cr_scenario", None)
    if cr is None:
        return
    rnd = MPRenderer(ax=ax)
    params = MPDrawParams()
    params.time_begin = int(time_step)
    params.dynamic_obstacle.draw_icon = False
    params.dynamic_obstacle.show_label = False
    params.lanelet_network.lanelet.show_label = False
    cr.draw(rnd, draw_params=params)
    rnd.render()
