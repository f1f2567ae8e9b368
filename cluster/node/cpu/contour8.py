"""The ``corners`` contour of a sample's 8 texels in one 8-wide vector (an LLVM intrinsic).

:func:`contour8` evaluates :func:`cluster.node.cpu.contours.corners_sil`'s per-texel
contour (docs/contract.md#curvature-contours) for the 8 neighbours at once and
returns their weighted sum. numba compiles the 8 texels' arithmetic as scalar
code (without branches, 16 square roots and 8 divisions per sample and set);
here each step is one operation on ``<8 x float>``. Per lane, with ``a = |N . V|`` and ``kv`` the
texel's curvature along the view (as :func:`cluster.reference.contours.contour_curve`)::

    r    = clamp(ev^2 * inv, 0, 1);  akv = |k2 + (k1 - k2) r|
    tau  = clamp(st akv, 0, 1);      tf  = clamp(sf akv, 0, 1)
    w    = sqrt(tau (2 - tau));      wf  = sqrt(tf (2 - tf))
    line = op                                       where a <= w
           op clamp((wf - a) / max(wf - w, 1e-20), 0, 1)   elsewhere

and the result is ``sum(weight * line)`` (a texel without a normal has weight 0).
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_LANES = 8
_V8 = ir.VectorType(ir.FloatType(), _LANES)
_T8 = types.UniTuple(types.float32, _LANES)


def _vector(builder: Any, tup: Any) -> Any:
    """An 8-tuple of float32 as ``<8 x float>``."""
    vec = ir.Constant(_V8, ir.Undefined)
    for i in range(_LANES):
        vec = builder.insert_element(
            vec, builder.extract_value(tup, i), ir.Constant(ir.IntType(32), i)
        )
    return vec


def _splat(builder: Any, x: Any) -> Any:
    vec = ir.Constant(_V8, ir.Undefined)
    for i in range(_LANES):
        vec = builder.insert_element(vec, x, ir.Constant(ir.IntType(32), i))
    return vec


def _call(builder: Any, name: str, *args: Any) -> Any:
    fnty = ir.FunctionType(_V8, [_V8] * len(args))
    return builder.call(cgutils.get_or_insert_function(builder.module, fnty, name), list(args))


def _min(builder: Any, a: Any, b: Any) -> Any:
    return builder.select(builder.fcmp_ordered("<", a, b), a, b)


def _max(builder: Any, a: Any, b: Any) -> Any:
    return builder.select(builder.fcmp_ordered(">", a, b), a, b)


def _contour8(
    typingctx: Any, a: Any, k1: Any, k2: Any, ev: Any, inv: Any, wt: Any, st: Any, sf: Any, op: Any
) -> Any:
    """``(|N . V|, k1, k2, ev, inv, weight)`` as 8-tuples of float32, then ``st, sf, op``."""
    if any(t != _T8 for t in (a, k1, k2, ev, inv, wt)) or any(
        t != types.float32 for t in (st, sf, op)
    ):
        return None
    sig = types.float32(_T8, _T8, _T8, _T8, _T8, _T8, types.float32, types.float32, types.float32)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        a, c1, c2, e, iv, w8 = (_vector(builder, t) for t in args[:6])
        vst, vsf, vop = (_splat(builder, x) for x in args[6:])
        zero, one = ir.Constant(_V8, [0.0] * _LANES), ir.Constant(_V8, [1.0] * _LANES)
        two, tiny = ir.Constant(_V8, [2.0] * _LANES), ir.Constant(_V8, [1e-20] * _LANES)
        r = _min(builder, _max(builder, builder.fmul(builder.fmul(e, e), iv), zero), one)
        kv = builder.fadd(c2, builder.fmul(builder.fsub(c1, c2), r))
        akv = _call(builder, "llvm.fabs.v8f32", kv)
        # (clamped below too: a pixel's size near a perspective eye may round below 0)
        tau = _min(builder, _max(builder, builder.fmul(vst, akv), zero), one)
        tf = _min(builder, _max(builder, builder.fmul(vsf, akv), zero), one)
        w = _call(builder, "llvm.sqrt.v8f32", builder.fmul(tau, builder.fsub(two, tau)))
        wf = _call(builder, "llvm.sqrt.v8f32", builder.fmul(tf, builder.fsub(two, tf)))
        den = _max(builder, builder.fsub(wf, w), tiny)
        ramp = _min(builder, _max(builder, builder.fdiv(builder.fsub(wf, a), den), zero), one)
        line = builder.select(builder.fcmp_ordered("<=", a, w), vop, builder.fmul(vop, ramp))
        prod = builder.fmul(line, w8)
        total = builder.extract_element(prod, ir.Constant(ir.IntType(32), 0))
        for i in range(1, _LANES):
            lane = builder.extract_element(prod, ir.Constant(ir.IntType(32), i))
            total = builder.fadd(total, lane)
        return total

    return sig, codegen


contour8: Any = intrinsic(_contour8)
