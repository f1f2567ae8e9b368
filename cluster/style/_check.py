"""Small validators for JSON documents: each names the field path and the value.

Every function takes the field ``path`` (``"sets[0].silhouette.width"``) and
the exception class to raise, so style and view errors stay distinguishable
while sharing one wording.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn

from cluster.errors import UserError


def fail(err: type[UserError], msg: str) -> NoReturn:
    raise err(msg)


def show(value: Any) -> str:
    """A short, JSON-like rendering of a bad value for error messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, float):
        text = repr(value) if math.isfinite(value) else str(value)
    else:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _fmt(x: float) -> str:
    return f"{x:g}"


def child(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def mapping(
    value: Any, path: str, err: type[UserError], allowed: Sequence[str]
) -> Mapping[str, Any]:
    """A JSON object whose keys are all in ``allowed``."""
    if not isinstance(value, Mapping):
        where = path or "document"
        fail(err, f"{where} must be an object, got {show(value)}")
    for key in value:
        if not isinstance(key, str) or key not in allowed:
            known = ", ".join(allowed)
            fail(err, f"unknown field {child(path, str(key))!s} (allowed: {known})")
    return value


def number(
    value: Any,
    path: str,
    err: type[UserError],
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """A finite JSON number (not a bool) within ``[lo, hi]`` (ends open on request)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(err, f"{path} must be a number, got {show(value)}")
    x = float(value)
    if not math.isfinite(x):
        fail(err, f"{path} must be a finite number, got {show(value)}")
    below = lo is not None and (x <= lo if lo_open else x < lo)
    above = hi is not None and (x >= hi if hi_open else x > hi)
    if below or above:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else _fmt(lo)
        hi_s = "inf" if hi is None else _fmt(hi)
        fail(err, f"{path} must be in {left}{lo_s}, {hi_s}{right}, got {show(value)}")
    return x


def integer(value: Any, path: str, err: type[UserError], lo: int, hi: int) -> int:
    """A JSON integer (``512`` or ``512.0``; not a bool) within ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(err, f"{path} must be an integer, got {show(value)}")
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        fail(err, f"{path} must be an integer, got {show(value)}")
    n = int(value)
    if not lo <= n <= hi:
        fail(err, f"{path} must be in [{lo}, {hi}], got {show(value)}")
    return n


def boolean(value: Any, path: str, err: type[UserError]) -> bool:
    if not isinstance(value, bool):
        fail(err, f"{path} must be true or false, got {show(value)}")
    return value


def string(value: Any, path: str, err: type[UserError], max_len: int = 64) -> str:
    if not isinstance(value, str):
        fail(err, f"{path} must be a string, got {show(value)}")
    if len(value) > max_len:
        fail(err, f"{path} must be at most {max_len} characters, got {len(value)}")
    return value


def choice(value: Any, path: str, err: type[UserError], options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        opts = " or ".join(repr(o) for o in options)
        fail(err, f"{path} must be {opts}, got {show(value)}")
    return value


def array(
    value: Any,
    path: str,
    err: type[UserError],
    length: int | None = None,
    min_len: int = 0,
    max_len: int | None = None,
) -> list[Any]:
    """A JSON array, of exactly ``length`` items or between ``min_len`` and ``max_len``."""
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
        fail(err, f"{path} must be an array, got {show(value)}")
    n = len(value)
    if length is not None and n != length:
        fail(err, f"{path} must have {length} items, got {n}")
    if n < min_len:
        what = "must not be empty" if min_len == 1 else f"must have at least {min_len} items"
        fail(err, f"{path} {what}, got {n}")
    if max_len is not None and n > max_len:
        fail(err, f"{path} must have at most {max_len} items, got {n}")
    return list(value)


def vector(
    value: Any,
    path: str,
    err: type[UserError],
    n: int = 3,
    lo: float | None = None,
    hi: float | None = None,
) -> tuple[float, ...]:
    items = array(value, path, err, length=n)
    return tuple(number(v, child(path, i), err, lo, hi) for i, v in enumerate(items))


def nonzero_vector(value: Any, path: str, err: type[UserError], bound: float) -> tuple[float, ...]:
    vec = vector(value, path, err, 3, -bound, bound)
    if math.sqrt(sum(c * c for c in vec)) < 1e-9:
        fail(err, f"{path} must not be the zero vector, got {show(list(vec))}")
    return vec


def colour(value: Any, path: str, err: type[UserError]) -> tuple[float, float, float]:
    return vector(value, path, err, 3, 0.0, 1.0)  # type: ignore[return-value]


def control_points(
    value: Any,
    path: str,
    err: type[UserError],
    arity: int,
    x_range: tuple[float, float] | None,
    y_range: tuple[float, float],
    x_note: str = "",
) -> tuple[tuple[float, ...], ...]:
    """Sorted piecewise-linear control points ``[x, y1, ..., y(arity-1)]``.

    Equal neighbouring ``x`` are allowed (a step); decreasing ``x`` is not.
    """
    items = array(value, path, err, min_len=1, max_len=256)
    out: list[tuple[float, ...]] = []
    for i, point in enumerate(items):
        p = child(path, i)
        if isinstance(point, str | bytes | Mapping) or not isinstance(point, Sequence):
            fail(err, f"{p} must be an array of {arity} numbers, got {show(point)}")
        if len(point) != arity:
            fail(err, f"{p} must have {arity} numbers, got {len(point)}")
        x_lo, x_hi = x_range if x_range is not None else (None, None)
        x = number(point[0], child(p, 0), err, x_lo, x_hi)
        ys = [number(v, child(p, j + 1), err, *y_range) for j, v in enumerate(point[1:])]
        if out and x < out[-1][0]:
            note = f" {x_note}" if x_note else ""
            fail(
                err,
                f"{path} must be sorted by their first number{note}: "
                f"{p}[0] = {_fmt(x)} comes after {_fmt(out[-1][0])}",
            )
        out.append((x, *ys))
    return tuple(out)
