"""``riskplan doctor``: check every real component, one line each; non-zero exit if one is missing."""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable
from pathlib import Path

DEFAULT = Path(__file__).resolve().parents[2] / "scenarios" / "DEU_IV21-3_1_T-1.xml"


def add_parser(sub) -> None:
    p = sub.add_parser("doctor", help="check that every real component works",
                       description="Check every real component (one line each); exit 1 if one fails.")
    p.set_defaults(func=doctor)


def _version(dist: str) -> str:
    from importlib.metadata import version

    return version(dist)


def _commonroad() -> str:
    return f"commonroad-io {_version('commonroad-io')}"


def _scenario_stack() -> str:
    from riskplan.scenario import load_scenario

    sc = load_scenario(DEFAULT)
    hit = sc.judge.collision(sc.ego_initial[:2], float(sc.ego_initial[4]), 0)
    return (f"drivability checker {_version('commonroad-drivability-checker')}, route planner "
            f"{_version('commonroad-route-planner')}, clcs {_version('commonroad-clcs')}: "
            f"{sc.scenario_id} loaded, route {sc.road.length:.0f} m, collision check at start: {hit or 'free'}")


def _casadi() -> str:
    import casadi as ca

    x = ca.MX.sym("x", 2)
    nlp = {"x": x, "f": (x[0] - 1) ** 2 + (x[1] - 2) ** 2, "g": x[0] + x[1]}
    out = []
    for plugin in ("ipopt", "fatrop"):
        if not ca.has_nlpsol(plugin):
            raise RuntimeError(f"casadi {ca.__version__} has no {plugin} plugin")
    s = ca.nlpsol("s", "ipopt", nlp, {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    sol = s(x0=[0, 0], lbg=-10, ubg=10)
    if abs(float(sol["x"][0]) - 1) > 1e-6:
        raise RuntimeError("IPOPT returned a wrong optimum")
    out.append("IPOPT solves a test NLP")
    try:
        import numpy as np

        from riskplan.primitives import solve_min_jerk

        sol = solve_min_jerk(np.array([0.0, 0.0, 0.0, 10.0, 0.0, 30.0, 0.0, 0.0]), solver="fatrop")
        if sol.status != 0 or abs(float(sol.states[-1, 0]) - 30.0) > 1e-3:
            raise RuntimeError(f"fatrop minimum-jerk OCP failed (status {sol.status})")
        out.append("fatrop solves the minimum-jerk OCP (straight 30 m)")
    except ImportError:
        out.append("fatrop plugin present")
    return f"casadi {ca.__version__}: " + ", ".join(out)


def _acados() -> str:
    from riskplan.planning.acados_support import tiny_ocp_check

    t0 = time.perf_counter()
    ok, msg = tiny_ocp_check()
    if not ok:
        raise RuntimeError(f"tiny OCP failed: {msg}")
    return f"acados (comma-deps-acados {_version('comma-deps-acados')}) SQP+HPIPM tiny OCP: {msg} " \
           f"({time.perf_counter() - t0:.1f} s incl. build/load)"


def _torch() -> str:
    import torch

    return f"torch {torch.__version__}, {torch.get_num_threads()} threads"


def _frenetix() -> str:
    import frenetix

    names = [n for n in ("TrajectoryHandler", "TrajectorySample") if hasattr(frenetix, n)]
    if len(names) < 2:
        raise RuntimeError("frenetix lacks TrajectoryHandler/TrajectorySample")
    return f"frenetix {_version('frenetix')}: {', '.join(names)}"


def _ray() -> str:
    import ray

    return f"ray {ray.__version__}"


def _numba() -> str:
    import llvmlite.binding as ll
    import numba

    from riskplan.risk import loop_choice

    return (f"numba {numba.__version__}, compiling for {ll.get_host_cpu_name()}; the exact risk's default loop: "
            f"{loop_choice.REASON}")


def _wale_net() -> str:
    import cv2

    from riskplan.scenario.wale_net import _load_network

    net, args = _load_network(1)
    return (f"wale-net {_version('wale-net')} (weights loaded, {args['out_length']} steps), "
            f"opencv-python-headless {cv2.__version__}")


CHECKS: list[tuple[str, Callable[[], str]]] = [
    ("commonroad-io", _commonroad),
    ("scenario stack", _scenario_stack),
    ("casadi", _casadi),
    ("acados", _acados),
    ("torch", _torch),
    ("frenetix", _frenetix),
    ("ray", _ray),
    ("numba", _numba),
    ("wale-net", _wale_net),
]


def doctor(args: argparse.Namespace) -> int:
    failed = 0
    for name, check in CHECKS:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                msg = check()
            print(f"ok    {name:15s} {msg}", flush=True)
        except Exception as exc:  # every failure is one line, the run goes on
            failed += 1
            print(f"FAIL  {name:15s} {type(exc).__name__}: {exc}", flush=True)
    print(f"{len(CHECKS) - failed} of {len(CHECKS)} components ok")
    return 1 if failed else 0
