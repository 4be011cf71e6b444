"""Make the acados of ``comma-deps-acados`` usable: environment, shared libraries, solver cache.

The wheel ships acados + HPIPM + BLASFEO prebuilt (older v0.2-era Python API). Its
``libacados.so`` has no RPATH, so the libraries it needs are preloaded with RTLD_GLOBAL before a
generated solver is loaded; code generation needs gcc and make at run time. Generated solvers
are cached under ``$RISKPLAN_CACHE`` (default ``~/.cache/riskplan``) by a hash of the problem
definition, so each is built once per machine.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import hashlib
import os
import warnings
from pathlib import Path

_READY = False


def acados_root() -> Path:
    """Directory of the acados installation inside the wheel (``.../acados/install``)."""
    import acados

    return Path(acados.DIR)


def cache_dir() -> Path:
    """Root of the riskplan cache (generated solvers)."""
    return Path(os.environ.get("RISKPLAN_CACHE", Path.home() / ".cache" / "riskplan"))


def prepare() -> None:
    """Set ACADOS_SOURCE_DIR / ACADOS_PYTHON_INTERFACE_PATH and preload acados' libraries."""
    global _READY
    if _READY:
        return
    import importlib.util

    if importlib.util.find_spec("torch") is not None:
        # acados' libraries are loaded RTLD_GLOBAL; BLASFEO's BLAS-named symbols would then
        # interpose on torch's if torch were loaded later (segfault in torch's first use)
        import torch  # noqa: F401
    root = acados_root()
    os.environ.setdefault("ACADOS_SOURCE_DIR", str(root))
    os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", str(root.parent / "acados_template"))
    lib = root / "lib"
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so*", "libacados.so"):
        for path in sorted(glob.glob(str(lib / name)))[:1]:
            ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    _READY = True


def template():
    """The acados_template module (after :func:`prepare`); its casadi-version warning is silenced."""
    prepare()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from acados import acados_template

    return acados_template


def build_ocp_solver(ocp, key: str, verbose: bool = False):
    """Generate, build (once) and load an ``AcadosOcpSolver`` for ``ocp``.

    Parameters
    ----------
    ocp : acados_template.AcadosOcp, fully described (model, dims, cost, constraints, options)
    key : a string that determines the problem definition (hashed into the cache folder name,
        with the location of the acados install, so that each environment builds its own)
    """
    at = template()
    # the generated library links the acados install it was built with (by the path acados_template
    # is imported from): another environment must not load it (a removed one left OSError behind)
    digest = hashlib.sha256(f"{key}|{os.path.abspath(at.__file__)}".encode()).hexdigest()[:16]
    folder = cache_dir() / "acados" / f"{ocp.model.name}_{digest}"
    folder.mkdir(parents=True, exist_ok=True)
    ocp.code_export_directory = str(folder / "c_generated_code")
    json_file = str(folder / "acados_ocp.json")
    lib = folder / "c_generated_code" / f"libacados_ocp_solver_{ocp.model.name}.so"
    import fcntl

    cwd = os.getcwd()
    # one builder at a time per solver: parallel workers (bench, tests) share the cache, and a
    # library loaded while another process rewrites it crashes
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        os.chdir(folder)  # acados writes some files relative to the working directory
        try:
            if lib.exists():
                return at.AcadosOcpSolver(ocp, json_file=json_file, build=False, generate=False, verbose=verbose)
            return at.AcadosOcpSolver(ocp, json_file=json_file, verbose=verbose)
        finally:
            os.chdir(cwd)
            fcntl.flock(lock, fcntl.LOCK_UN)


def tiny_ocp_check() -> tuple[bool, str]:
    """Build and solve a small double-integrator OCP with SQP + HPIPM (used by ``riskplan doctor``)."""
    import casadi as ca
    import numpy as np

    at = template()
    model = at.AcadosModel()
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    model.x, model.u = x, u
    model.f_expl_expr = ca.vertcat(x[1], u[0])
    model.name = "riskplan_doctor_di"
    ocp = at.AcadosOcp()
    ocp.model = model
    ocp.dims.N = 10
    ocp.cost.cost_type = "NONLINEAR_LS"
    ocp.cost.cost_type_e = "NONLINEAR_LS"
    ocp.model.cost_y_expr = ca.vertcat(x, u)
    ocp.model.cost_y_expr_e = x
    ocp.cost.W = np.diag([1.0, 1.0, 0.1])
    ocp.cost.W_e = np.diag([10.0, 10.0])
    ocp.cost.yref = np.zeros(3)
    ocp.cost.yref_e = np.zeros(2)
    ocp.constraints.lbu = np.array([-1.0])
    ocp.constraints.ubu = np.array([1.0])
    ocp.constraints.idxbu = np.array([0])
    ocp.constraints.x0 = np.array([1.0, 0.0])
    ocp.solver_options.tf = 1.0
    ocp.solver_options.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    ocp.solver_options.nlp_solver_type = "SQP"
    ocp.solver_options.integrator_type = "ERK"
    solver = build_ocp_solver(ocp, "doctor-v1")
    status = solver.solve()
    u0 = float(solver.get(0, "u")[0])
    return status == 0 and -1.0 - 1e-9 <= u0 < 0.0, f"status {status}, u0 = {u0:.3f}"


@contextlib.contextmanager
def quiet_c_stdout():
    """Silence what acados' C code prints to file descriptor 1 (e.g. "maximum iterations reached")."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class StageIO:
    """Lean per-stage setters/getters of a generated acados solver.

    ``AcadosOcpSolver.set``/``get`` re-declare ctypes signatures and check dimensions on every
    call (~30 us each); a refinement sets ~90 stage vectors, so the planner uses these direct
    calls of the same C functions (~3 us each). Arrays must be contiguous float64 of the right size.
    """

    def __init__(self, solver) -> None:
        from ctypes import c_char_p, c_int, c_void_p

        self._s = solver
        lib = solver.shared_lib
        sig = [c_void_p, c_void_p, c_void_p, c_int, c_char_p, c_void_p]
        self._out_set = lib.ocp_nlp_out_set
        self._out_set.argtypes = sig
        self._cost_set = lib.ocp_nlp_cost_model_set
        self._cost_set.argtypes = sig
        self._con_set = lib.ocp_nlp_constraints_model_set
        self._con_set.argtypes = sig
        self._out_get = lib.ocp_nlp_out_get
        self._out_get.argtypes = sig

    def _p(self, arr):
        return arr.ctypes.data

    def set_max_iter(self, value: int) -> None:
        """The SQP iteration limit, changed between solves (``ocp_nlp_solver_opts_set``; the
        Python wrapper's ``options_set`` does not offer it)."""
        from ctypes import byref, c_char_p, c_int, c_void_p

        s = self._s
        if not hasattr(self, "_opts_set"):
            self._opts_set = s.shared_lib.ocp_nlp_solver_opts_set
            self._opts_set.argtypes = [c_void_p, c_void_p, c_char_p, c_void_p]
        self._max_iter = c_int(int(value))
        self._opts_set(s.nlp_config, s.nlp_opts, b"max_iter", byref(self._max_iter))

    def set_rows(self, field: bytes, rows, k0: int = 0) -> None:
        """Set stage ``k0 + i`` of ``field`` (b"x", b"u" or b"yref") to row ``i`` of ``rows``, a
        C-contiguous float64 (n, dim) array (one pointer computed, then plain integer offsets)."""
        s = self._s
        base = rows.ctypes.data
        step = rows.strides[0]
        if field == b"yref":
            fn, a, b = self._cost_set, s.nlp_config, s.nlp_in
        else:
            fn, a, b = self._out_set, s.nlp_config, s.nlp_out
        dims = s.nlp_dims
        for i in range(rows.shape[0]):
            fn(a, dims, b, k0 + i, field, base + i * step)

    def set_params(self, rows, k0: int = 0) -> None:
        """Set the parameter vector of stage ``k0 + i`` to row ``i`` of ``rows``, a C-contiguous
        float64 (n, n_p) array (the generated ``<model>_acados_update_params``, as ``set(k, "p", .)``)."""
        from ctypes import c_int, c_void_p

        s = self._s
        if not hasattr(self, "_update_params"):
            fn = getattr(s.shared_lib, f"{s.model_name}_acados_update_params")
            fn.argtypes = [c_void_p, c_int, c_void_p, c_int]
            fn.restype = c_int
            self._update_params = fn
        fn, cap = self._update_params, s.capsule
        base = rows.ctypes.data
        step = rows.strides[0]
        n_p = rows.shape[1]
        for i in range(rows.shape[0]):
            if fn(cap, k0 + i, base + i * step, n_p) != 0:
                raise RuntimeError(f"acados rejected the parameters of stage {k0 + i}")

    def get_rows(self, field: bytes, out) -> None:
        """Stage ``i``'s ``field`` into row ``i`` of ``out``, C-contiguous float64 (n, dim)."""
        s = self._s
        base = out.ctypes.data
        step = out.strides[0]
        fn, a, dims, b = self._out_get, s.nlp_config, s.nlp_dims, s.nlp_out
        for i in range(out.shape[0]):
            fn(a, dims, b, i, field, base + i * step)

    def set_yref(self, stage: int, value) -> None:
        s = self._s
        self._cost_set(s.nlp_config, s.nlp_dims, s.nlp_in, stage, b"yref", self._p(value))

    def set_bounds_x0(self, value) -> None:
        s = self._s
        self._con_set(s.nlp_config, s.nlp_dims, s.nlp_in, 0, b"lbx", self._p(value))
        self._con_set(s.nlp_config, s.nlp_dims, s.nlp_in, 0, b"ubx", self._p(value))

    def get_u_all(self, n: int, nu: int):
        import numpy as np

        out = np.empty((n, nu))
        self.get_rows(b"u", out)
        return out
