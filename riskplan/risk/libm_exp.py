"""``exp`` for the risk kernels, called straight from the C library.

numba lowers ``math.exp`` to a call of its own helper ``numba_exp``, which calls glibc's
compatibility symbol ``exp@GLIBC_2.2.5``, a wrapper that adds SVID error handling before the
actual routine. That is two extra calls per exp; the kernels make about a hundred exp calls per
close pair, and perf put the two wrappers at about 6 % of the planning batch. :func:`exp` calls the
library's default ``exp`` symbol (on glibc >= 2.29 the routine itself) under its own name
``riskplan_exp``, so numba's global symbol table is left as it is.

The symbol is registered at import, before any kernel that uses it is compiled or loaded from
numba's cache (cached object code refers to it by name). Where no C library ``exp`` can be found,
or it disagrees with ``math.exp`` on a few test values, numba's own helper is registered under the
same name: the kernels are then as before. Results are bit-identical either way (same routine).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math

import llvmlite.binding as llb
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["exp", "SOURCE"]

_SYMBOL = "riskplan_exp"
_CHECK = (0.0, -0.5, -1e-300, -3.75, -20.0, -745.0, -800.0, 1.0, 7.5e-3)


def _agrees(addr: int) -> bool:
    fn = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double)(addr)
    return all(fn(x) == math.exp(x) for x in _CHECK)


def _libm_exp_address() -> tuple[int, str] | None:
    """Address of the C library's exp routine (and its name) if it agrees bit for bit with
    ``math.exp`` on test values, else None.

    First glibc's ``__exp_finite`` (an ifunc: ``dlvsym`` returns the routine chosen for this CPU,
    e.g. ``__ieee754_exp_fma``, without the errno wrapper; the kernels' arguments are finite),
    then the default ``exp``.
    """
    name = ctypes.util.find_library("m")
    try:
        lib = ctypes.CDLL(name or "libm.so.6")
    except OSError:
        return None
    try:
        libc = ctypes.CDLL(None)
        dlvsym = libc.dlvsym
        dlvsym.restype = ctypes.c_void_p
        dlvsym.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_char_p]
        addr = dlvsym(lib._handle, b"__exp_finite", b"GLIBC_2.15")
        if addr and _agrees(addr):
            return addr, "libm __exp_finite"
    except (OSError, AttributeError):
        pass
    try:
        addr = ctypes.cast(lib.exp, ctypes.c_void_p).value
    except AttributeError:
        return None
    if addr and _agrees(addr):
        return addr, "libm exp"
    return None


def _register() -> str:
    found = _libm_exp_address()
    if found is not None:
        llb.add_symbol(_SYMBOL, found[0])
        return found[1]
    from numba import _helperlib

    llb.add_symbol(_SYMBOL, _helperlib.c_helpers["exp"])
    return "numba"


#: Which routine :func:`exp` calls: "libm __exp_finite", "libm exp" or "numba" (numba's helper).
SOURCE = _register()


@intrinsic
def exp(typingctx, x):
    """``exp(x)`` for a float64 ``x`` inside numba-compiled code (see the module docstring)."""
    if not isinstance(x, types.Float):
        return None
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, _SYMBOL)
        (val,) = args
        if signature.args[0] != types.float64:
            val = context.cast(builder, val, signature.args[0], types.float64)
        return builder.call(fn, [val])

    return sig, codegen
