"""Small vector operations for the numba CPU kernels (LLVM intrinsics).

numba compiles the kernels' 8-corner palette blend to one scalar
multiply-add per unit and corner (LLVM's vectoriser leaves it alone). These
intrinsics do a palette row's units in one vector multiply-add instead:
``fma4``/``fma8`` add ``w`` times 4 or 8 consecutive float32 of an array to a
tuple of 4 or 8 float32, which LLVM keeps in one SSE/AVX register across
calls; ``lerp4`` reads a table row at a fractional entry (the row plus a
fraction of its stored step to the next one). ``ld`` reads an element by
flat index without numba's negative-index wrap (two instructions per read
in the hottest loop).

The caller guarantees the flat offsets are in range; nothing is checked.

numba's on-disk cache of the kernels is keyed on their own files, not on
this module: after editing this file, touch ``ray.py`` and ``kernels.py`` (or
clear ``cluster/node/cpu/__pycache__``) so the kernels are compiled again.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _fma_row(width: int) -> Any:
    tup = types.UniTuple(types.float32, width)

    def typer(typingctx: Any, acc: Any, w: Any, arr: Any, off: Any) -> Any:
        if not (isinstance(arr, types.Array) and arr.dtype == types.float32 and arr.layout == "C"):
            return None
        sig = tup(tup, types.float32, arr, types.intp)

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            acc_v, w_v, arr_v, off_v = args
            ary = context.make_array(sig.args[2])(context, builder, arr_v)
            ptr = builder.gep(ary.data, [off_v], inbounds=True)
            vty = ir.VectorType(ir.FloatType(), width)
            row = builder.load(builder.bitcast(ptr, vty.as_pointer()), align=4)
            accv = ir.Constant(vty, ir.Undefined)
            wv = ir.Constant(vty, ir.Undefined)
            for i in range(width):
                lane = ir.Constant(ir.IntType(32), i)
                accv = builder.insert_element(accv, builder.extract_value(acc_v, i), lane)
                wv = builder.insert_element(wv, w_v, lane)
            fnty = ir.FunctionType(vty, [vty, vty, vty])
            fma = cgutils.get_or_insert_function(builder.module, fnty, f"llvm.fma.v{width}f32")
            res = builder.call(fma, [wv, row, accv])
            out = cgutils.get_null_value(context.get_value_type(tup))
            for i in range(width):
                lane = ir.Constant(ir.IntType(32), i)
                out = builder.insert_value(out, builder.extract_element(res, lane), i)
            return out

        return sig, codegen

    typer.__name__ = f"fma{width}"
    typer.__doc__ = f"``acc + w * arr.flat[off:off + {width}]``, ``acc`` {width} float32."
    return intrinsic(typer)


fma4 = _fma_row(4)
fma8 = _fma_row(8)


def _lerp4(typingctx: Any, arr: Any, off: Any, f: Any) -> Any:
    """``arr.flat[off:off + 4] + f * arr.flat[off + 4:off + 8]``, 4 float32 (a table row and
    its step to the next row: the row read at a fractional entry)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.float32 and arr.layout == "C"):
        return None
    tup = types.UniTuple(types.float32, 4)
    sig = tup(arr, types.intp, types.float32)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        arr_v, off_v, f_v = args
        ary = context.make_array(sig.args[0])(context, builder, arr_v)
        vty = ir.VectorType(ir.FloatType(), 4)
        ptr = builder.gep(ary.data, [off_v], inbounds=True)
        row = builder.load(builder.bitcast(ptr, vty.as_pointer()), align=4)
        step_ptr = builder.gep(ptr, [ir.Constant(ir.IntType(64), 4)], inbounds=True)
        step = builder.load(builder.bitcast(step_ptr, vty.as_pointer()), align=4)
        fv = ir.Constant(vty, ir.Undefined)
        for i in range(4):
            fv = builder.insert_element(fv, f_v, ir.Constant(ir.IntType(32), i))
        fnty = ir.FunctionType(vty, [vty, vty, vty])
        fma = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.v4f32")
        res = builder.call(fma, [fv, step, row])
        out = cgutils.get_null_value(context.get_value_type(tup))
        for i in range(4):
            lane = ir.Constant(ir.IntType(32), i)
            out = builder.insert_value(out, builder.extract_element(res, lane), i)
        return out

    return sig, codegen


lerp4: Any = intrinsic(_lerp4)


def _ld(typingctx: Any, arr: Any, off: Any) -> Any:
    """``arr.flat[off]`` of a C-contiguous array, ``off`` known to be in range."""
    if not (isinstance(arr, types.Array) and arr.layout == "C"):
        return None
    sig = arr.dtype(arr, types.intp)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.load(builder.gep(ary.data, [args[1]], inbounds=True))

    return sig, codegen


ld: Any = intrinsic(_ld)
