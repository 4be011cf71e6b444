"""Configuration of the hybrid planner and its variants (paper Tables "Parameter set" and
"Partial cost terms")."""

from __future__ import annotations

from dataclasses import dataclass, field

from riskplan.planning.fallback import FallbackConfig
from riskplan.planning.refine import RefineConfig
from riskplan.planning.risk_refine import RiskRefineConfig


@dataclass(frozen=True)
class SamplingConfig:
    """Risk-aware goal sampling (paper Sec. "Risk-aware Goal State Selection").

    Attributes
    ----------
    horizon : planning horizon T [s] (Table "Parameter set": 3 s)
    dt : step [s] (0.1 s)
    dx : longitudinal sampling density along the reference path [m] (2 m)
    dy : lateral sampling density [m] (2 m)
    dtheta : orientation sampling density around the path tangent [rad] (0.16 rad)
    n_theta_side : heading samples on each side of the tangent (ours: 2, i.e. 5 headings)
    p_coll_max : collision threshold P_coll,max (Table "Parameter set": 0.01), applied to the goal
        states and to the trajectory collision probability of the candidates (paper: "ranked using a
        multi-objective cost and a risk threshold")
    keep_lowest : goal states kept, the lowest-risk first, when none is below the threshold (paper: 100)
    top_up : (ours, opt-in, planner ``hybrid-topup``; not yet measured in closed loop at scale) goals
        outside the network's domain are dropped before the threshold, and where fewer than
        ``keep_lowest`` goals are below it the lowest-risk others top them up to ``keep_lowest``
    domain_first : (ours, opt-in, planner ``hybrid-domain-first``; not yet measured in closed loop
        at scale) goals outside the network's domain are dropped before the threshold, so that the
        paper's "none below P_coll,max: keep the keep_lowest lowest-risk ones" applies to goals the
        network can take (by default a cycle whose goals below the threshold all lie outside the
        domain ends in the fallback: "no goal state inside the MP-RBFN training domain", the last
        plan's status in 12 of the hybrid's 83 dev-600 collisions under WaleNet); and where no
        primitive is left, the last plan, shifted (``HybridConfig.reuse_previous``), is still a
        candidate. ``top_up`` implies the first half
    ego_sigma : standard deviation of the ego position [m] in every risk evaluation (ours)
    min_goals : goal states wanted per cycle (ours, 1000): where the grid gives fewer (on-road,
        below the threshold), dx and dy are shrunk by a common factor and the grid resampled. With
        900 and 2 rounds (before session 23) the hybrid had a median of 683 candidates per cycle on
        quick-50 + dev-200 under constant velocity; issue 14 asks for at least 800 (BENCHMARKS.md)
    densify_rounds : resampling rounds at most (ours, 3); min_dx, min_dy : the finest densities [m]
    warm_grid : (ours) start a cycle's grid at the density the previous cycle (at most
        ``warm_grid_steps`` time steps earlier) ended with, instead of dx, dy, so that consecutive
        cycles of a run do not resample the coarse grids again; where that density gave more than
        1.3 min_goals, the next cycle starts coarser in proportion (never coarser than dx, dy);
        where the warm density gives more than 1.5 min_goals, the grid is resampled coarser in the
        same cycle (one round)
    footprint_margin : margin [m] the goal's footprint keeps from the lateral bounds (goals whose
        footprint leaves them are dropped before the network query)
    """

    horizon: float = 3.0
    dt: float = 0.1
    dx: float = 2.0
    dy: float = 2.0
    dtheta: float = 0.16
    n_theta_side: int = 2
    p_coll_max: float = 0.01
    keep_lowest: int = 100
    top_up: bool = False
    domain_first: bool = False
    ego_sigma: float = 0.1
    min_goals: int = 1000
    densify_rounds: int = 3
    min_dx: float = 0.5
    min_dy: float = 0.25
    warm_grid: bool = True
    warm_grid_steps: int = 10
    footprint_margin: float = 0.1

    def __post_init__(self) -> None:
        for name in ("horizon", "dt", "dx", "dy", "dtheta", "ego_sigma", "min_dx", "min_dy"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SamplingConfig.{name} must be positive")
        if not 0 < self.p_coll_max < 1 or self.keep_lowest < 1 or self.n_theta_side < 0:
            raise ValueError("SamplingConfig needs 0 < p_coll_max < 1, keep_lowest >= 1, n_theta_side >= 0")
        if self.min_goals < 0 or self.densify_rounds < 0 or self.warm_grid_steps < 1:
            raise ValueError("SamplingConfig needs min_goals >= 0, densify_rounds >= 0 and warm_grid_steps >= 1")

    @property
    def n_steps(self) -> int:
        return int(round(self.horizon / self.dt))


@dataclass(frozen=True)
class CostWeights:
    """Weights of the partial cost terms (paper Table "Partial cost terms"; (.) = terminal).

    Attributes
    ----------
    velocity, velocity_terminal : w_v = 1 (4), on (v - v_ref)^2
    acceleration : w_a = 0.1, on (a / a_bar_long)^2
    jerk : w_jerk = 0.1, on (da/dt / jerk_max)^2
    path, path_terminal : w_d = 1 (4), on the squared distance to the reference path
    orientation, orientation_terminal : w_theta = 1 (1), on (theta - theta_ref)^2
    collision : w_coll = 10, on C_coll = (100 P_c,zeta)^2
    road : weight of the integral of the squared distance [m^2 s] by which a footprint corner leaves
        the road bounds (ours; 0 by default: the hybrid planner rejects such candidates instead, and
        ranks the least-off-road ones only when every candidate leaves the bounds)
    road_margin : margin kept from the road bounds by the footprint corners [m] (ours)
    """

    velocity: float = 1.0
    velocity_terminal: float = 4.0
    acceleration: float = 0.1
    jerk: float = 0.1
    path: float = 1.0
    path_terminal: float = 4.0
    orientation: float = 1.0
    orientation_terminal: float = 1.0
    collision: float = 10.0
    road: float = 0.0
    road_margin: float = 0.1


@dataclass(frozen=True)
class HybridConfig:
    """The hybrid planner.

    Attributes
    ----------
    sampling, cost, refine : the stages' settings
    refine_backend : "acados" (paper: acados + HPIPM), "ipopt" or "fatrop"
    refine_attempts : candidates tried in cost order before the braking fallback
    use_refinement : whether to refine at all (False gives the ``rbfn-only`` variant)
    torch_threads : threads of the network's inference, set process-wide with
        ``torch.set_num_threads`` (1: one planner per process/core, the CLI's setting; 0: leave torch's
        setting alone, the library API's default)
    model_path : MP-RBFN checkpoint (None: $RISKPLAN_MODEL, else the one shipped in the package)
    check_road_boundary : check the trajectory the planner is about to return against the map's
        road boundary (the drivability checker's shapes, where the scenario provides them) over
        its whole horizon and take the next candidate if it touches it (beyond the paper: the
        lateral road bounds of the cost under-represent inner corners of sharp turns)
    boundary_checks : primitives checked against the road boundary, in cost order, to find the
        ``refine_attempts`` candidates that keep clear of it
    boundary_min_contact : when none keeps clear, candidates whose first contact is at least this
        many steps ahead are used (latest contact first; the planner replans long before it),
        else the braking fallback
    goal_timing : re-aim the reference velocity every cycle at the middle of the goal's time
        interval (same caps; :mod:`riskplan.planning.timing`; beyond the paper, whose reference
        velocity comes from the global planner once)
    risk_method : collision-probability model of the goal and trajectory risk ("exact", or the
        approximations "mahalanobis" and "gl21" of the ablation), used everywhere the planner
        scores risk, the fallback options included
    use_threshold : apply P_coll,max (goal states and trajectories); False is the
        ``hybrid-no-threshold`` ablation (the risk then enters only through the cost)
    road_rescue : when every candidate leaves the lateral road bounds, those within this [m] of
        the smallest excess are ranked (else none would be)
    fallback : the family of fallback manoeuvres (:class:`riskplan.planning.fallback.FallbackConfig`)
    max_combined_excess : candidates whose combined-acceleration constraint value
        ``(a / a_bar)^2 + (a_lat / a_lat_max)^2 - 1`` exceeds this somewhere are dropped before
        ranking (ours; 1.25: 1.5 times the ellipse; the refinement repairs mild violations, but a
        primitive far outside the limits is refined into a different trajectory with a different
        risk)
    reuse_previous : the last returned plan, shifted to the present (and extended by holding speed
        and steering), is one more candidate each cycle, checked and ranked like the others (ours:
        consistency between cycles; the paper's cycle starts afresh)
    degraded_rank : how the degraded mode (no candidate below P_coll,max) ranks its candidates, the
        refined ones and the fallback options: "cost" (the paper's cost, whose collision term then
        dominates; the fallback competes on the exact P_c,zeta) or "discounted" (ours, the default:
        by the discounted collision probability max_k P_k exp(-t_k / degraded_tau), the cost breaking
        ties: the planner replans every cycle, so risk far ahead is met again with sharper
        predictions, while risk in the next second is committed; under WaleNet on 198 dev-600
        scenarios 9 fewer at-fault collisions than "cost", BENCHMARKS.md "2026-12-22")
    threshold_on : what P_coll,max bounds: "probability" (the paper: the goal's collision probability
        and the trajectory's P_c,zeta) or "discounted" (ours, experimental: the goal's probability
        times exp(-T / degraded_tau) and the trajectory's discounted probability)
    degraded_tau : time constant [s] of the "discounted" ranking (ours: 1 s, chosen before any
        run and not tuned)
    refined_competes : when every refined attempt fails only P_coll,max (outside degraded mode),
        the least risky of them competes with the fallback family as in degraded mode (ranked as
        ``degraded_rank`` says, kept unless a fallback option is safer by ``fallback.switch_margin``)
        instead of the fallback taking over unconditionally (ours: a refined trajectory at
        P = 0.011 was replaced by a braking manoeuvre at P = 0.30 that a following car then hit)
    risk_refine : (ours, opt-in, planner ``hybrid-risk-refine``) when a refined trajectory fails
        P_coll,max, or in degraded mode, a second, risk-aware refinement of the same primitive
        (:mod:`riskplan.planning.risk_refine`: the tracking OCP plus the convexified exact risk,
        started from the plain solution) is tried and must pass the same checks; in degraded mode
        the less risky of the two competes (the paper's refinement has no collision terms: a
        primitive below P_coll,max was refined into a trajectory at P = 0.10)
    risk_refine_settings : its weights and rounds (:class:`RiskRefineConfig`)
    """

    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    cost: CostWeights = field(default_factory=CostWeights)
    refine: RefineConfig = field(default_factory=RefineConfig)
    refine_backend: str = "acados"
    refine_attempts: int = 3
    use_refinement: bool = True
    torch_threads: int = 1
    model_path: str | None = None
    check_road_boundary: bool = True
    boundary_checks: int = 60
    boundary_min_contact: int = 10
    goal_timing: bool = False
    risk_method: str = "exact"
    use_threshold: bool = True
    road_rescue: float = 0.25
    fallback: FallbackConfig = field(default_factory=FallbackConfig)
    max_combined_excess: float = 1.25
    reuse_previous: bool = True
    degraded_rank: str = "discounted"
    degraded_tau: float = 1.0
    threshold_on: str = "probability"
    refined_competes: bool = False
    risk_refine: bool = False
    risk_refine_settings: RiskRefineConfig = field(default_factory=RiskRefineConfig)

    def __post_init__(self) -> None:
        from riskplan.planning.risk_eval import RISK_METHODS

        if self.risk_method not in RISK_METHODS:
            raise ValueError(f"HybridConfig.risk_method must be one of {', '.join(RISK_METHODS)}")
        if self.threshold_on not in ("probability", "discounted"):
            raise ValueError("HybridConfig.threshold_on must be 'probability' or 'discounted'")
        if self.degraded_rank not in ("cost", "discounted") or not self.degraded_tau > 0:
            raise ValueError("HybridConfig needs degraded_rank 'cost' or 'discounted' and degraded_tau > 0")
        if self.road_rescue < 0 or self.refine_attempts < 1:
            raise ValueError("HybridConfig needs road_rescue >= 0 and refine_attempts >= 1")
