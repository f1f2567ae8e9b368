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
this module; :mod:`~cluster.node.cpu.cache_guard` drops it when this file changed.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _is_f32_rows(arr: Any) -> bool:
    """A C-contiguous float32 array, or an integer: the address of float32 data."""
    if isinstance(arr, types.Integer):
        return True
    return isinstance(arr, types.Array) and arr.dtype == types.float32 and arr.layout == "C"


def _rows_type(arr: Any) -> Any:
    """The argument type a row intrinsic takes for ``arr``: the array's, or an address."""
    return arr if isinstance(arr, types.Array) else types.intp


def _elements(context: Any, builder: Any, ty: Any, val: Any, elem: Any) -> Any:
    """Pointer to the first element: an array's data, or an address (``elem`` elements)."""
    if isinstance(ty, types.Integer):
        return builder.inttoptr(val, elem.as_pointer())
    return context.make_array(ty)(context, builder, val).data


def _fma_row(width: int) -> Any:
    tup = types.UniTuple(types.float32, width)

    def typer(typingctx: Any, acc: Any, w: Any, arr: Any, off: Any) -> Any:
        if not _is_f32_rows(arr):
            return None
        sig = tup(tup, types.float32, _rows_type(arr), types.intp)

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            acc_v, w_v, arr_v, off_v = args
            data = _elements(context, builder, sig.args[2], arr_v, ir.FloatType())
            ptr = builder.gep(data, [off_v], inbounds=True)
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
    if not _is_f32_rows(arr):
        return None
    tup = types.UniTuple(types.float32, 4)
    sig = tup(_rows_type(arr), types.intp, types.float32)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        arr_v, off_v, f_v = args
        data = _elements(context, builder, sig.args[0], arr_v, ir.FloatType())
        vty = ir.VectorType(ir.FloatType(), 4)
        ptr = builder.gep(data, [off_v], inbounds=True)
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


def _load_at(dtype: Any, llvm_type: Any) -> Any:
    def typer(typingctx: Any, addr: Any, off: Any) -> Any:
        if not isinstance(addr, types.Integer):
            return None
        sig = dtype(types.intp, types.intp)

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            ptr = builder.inttoptr(args[0], llvm_type.as_pointer())
            return builder.load(builder.gep(ptr, [args[1]], inbounds=True))

        return sig, codegen

    typer.__name__ = f"ld_{dtype}"
    typer.__doc__ = f"The {dtype} at element ``off`` of the data at address ``addr``."
    return intrinsic(typer)


#: Loads by address (``arr.ctypes.data``): code inlined into a loop holds no
#: array, so numba counts no references there (two atomic operations per array
#: and call otherwise).
ld_u8 = _load_at(types.uint8, ir.IntType(8))
ld_f32 = _load_at(types.float32, ir.FloatType())
ld_f64 = _load_at(types.float64, ir.DoubleType())


def _bits(typingctx: Any, x: Any) -> Any:
    """The bits of a float32 as an int32."""
    if x != types.float32:
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(32))

    return types.int32(types.float32), codegen


def _from_bits(typingctx: Any, i: Any) -> Any:
    """The float32 whose bits are the int32 ``i``."""
    if not isinstance(i, types.Integer):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        v = builder.trunc(args[0], ir.IntType(32)) if sig.args[0].bitwidth > 32 else args[0]
        return builder.bitcast(v, ir.FloatType())

    return types.float32(i), codegen


float_bits: Any = intrinsic(_bits)
float_of_bits: Any = intrinsic(_from_bits)
