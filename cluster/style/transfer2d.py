"""2-D transfer functions over (value, gradient magnitude): primitives and their table.

A set's ``transfer.primitives`` (docs/style.md, docs/contract.md#2-d-transfer-functions)
is a list of rectangles and triangles in the plane of the transfer's value axis
(data units for ``space="value"``, 0..255 for ``"index"``) and the normalised
gradient magnitude ``g`` in [0, 1] (magnitude byte / 255). Each has one colour
and one opacity (per ``dref``); later primitives lie over earlier ones.

The palette is a table of ``256 x MAG_ENTRIES`` RGBA entries per set: entry
``(i, j)`` holds the primitives composited at value ``x_i`` (``levels[i]`` or
``i``) and ``g_j = j / (MAG_ENTRIES - 1)``. :func:`mag_entry` says which row a
magnitude byte reads in the corners classification, :func:`mag_position`
where a blended magnitude falls in the interpolated one.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.errors import UserError
from cluster.style import _check as ck
from cluster.style.errors import StyleError

#: Entries of the table along the magnitude axis (docs/performance.md, "2-D transfer
#: functions": 64 rows cost no more than 32 and halve the step of the axis).
MAG_ENTRIES = 64
MAX_PRIMITIVES = 16
SHAPES = ("rectangle", "triangle")


@dataclass(frozen=True)
class Rectangle:
    """``value`` x ``gradient`` (closed), one colour and opacity."""

    shape: str = "rectangle"
    value: tuple[float, float] = (0.0, 255.0)
    gradient: tuple[float, float] = (0.0, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    opacity: float = 1.0


@dataclass(frozen=True)
class Triangle:
    """The closed triangle of three ``(value, gradient)`` vertices."""

    shape: str = "triangle"
    vertices: tuple[tuple[float, float], ...] = ((0.0, 0.0), (255.0, 0.0), (0.0, 1.0))
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    opacity: float = 1.0


Primitive = Rectangle | Triangle


def _interval(
    value: Any, path: str, err: type[UserError], lo: Any, hi: Any, names: str
) -> tuple[float, float]:
    a, b = ck.vector(value, path, err, 2, lo, hi)
    if not a < b:
        ck.fail(err, f"{path} must have {names} (a primitive of zero area), got {ck.show(value)}")
    return a, b


def _cross(a: Any, b: Any, c: Any) -> float:
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _primitive(d: Any, path: str, err: type[UserError], x_range: Any) -> Primitive:
    c = ck.child
    if not isinstance(d, Mapping):
        ck.mapping(d, path, err, ["shape"])
    if "shape" not in d:
        ck.fail(err, f"{c(path, 'shape')} is required ({' or '.join(map(repr, SHAPES))})")
    shape = ck.choice(d["shape"], c(path, "shape"), err, SHAPES)
    lo, hi = x_range if x_range is not None else (None, None)
    common = ["shape", "color", "opacity"]
    if shape == "rectangle":
        d = ck.mapping(d, path, err, [*common, "value", "gradient"])
        for key in ("value", "gradient"):
            if key not in d:
                ck.fail(err, f"{c(path, key)} is required for a rectangle")
        value = _interval(d["value"], c(path, "value"), err, lo, hi, "v0 < v1")
        gradient = _interval(d["gradient"], c(path, "gradient"), err, 0.0, 1.0, "g0 < g1")
        colour, opacity = _paint(d, path, err)
        return Rectangle(shape, value, gradient, colour, opacity)
    d = ck.mapping(d, path, err, [*common, "vertices"])
    if "vertices" not in d:
        ck.fail(err, f"{c(path, 'vertices')} is required for a triangle")
    where = c(path, "vertices")
    items = ck.array(d["vertices"], where, err, length=3)
    verts = []
    for i, v in enumerate(items):
        vx, vg = ck.array(v, c(where, i), err, length=2)
        x = ck.number(vx, c(c(where, i), 0), err, lo, hi)
        g = ck.number(vg, c(c(where, i), 1), err, 0.0, 1.0)
        verts.append((x, g))
    a, b, q = (np.asarray(v, np.float64) for v in verts)
    scale = float(np.linalg.norm(b - a) * np.linalg.norm(q - a))
    if not abs(_cross(a, b, q)) > 1e-9 * scale:
        ck.fail(err, f"{where} must span a triangle of non-zero area, got {ck.show(items)}")
    colour, opacity = _paint(d, path, err)
    return Triangle(shape, tuple(verts), colour, opacity)


def _paint(d: Any, path: str, err: type[UserError]) -> tuple[tuple[float, float, float], float]:
    colour = ck.colour(d.get("color", (1.0, 1.0, 1.0)), ck.child(path, "color"), err)
    opacity = ck.number(d.get("opacity", 1.0), ck.child(path, "opacity"), err, 0.0, 1.0)
    return colour, opacity


def parse_primitives(
    value: Any, path: str, err: type[UserError], space: str
) -> tuple[Primitive, ...]:
    """``transfer.primitives``: 1..16 primitives (``[]`` or ``null``: none, the 1-D TF)."""
    if value is None:
        return ()
    items = ck.array(value, path, err, max_len=MAX_PRIMITIVES)
    x_range = (0.0, 255.0) if space == "index" else None
    return tuple(_primitive(p, ck.child(path, i), err, x_range) for i, p in enumerate(items))


def check_volume(style: Any, meta: Any) -> None:
    """Every primitive of a ``"value"``-space transfer inside the volume's histogram range.

    The range is ``[levels[0], levels[255]]`` (index space is checked by the
    document itself). Raises :class:`StyleError` naming the field; a ``meta``
    without levels (none yet) checks nothing.
    """
    err = StyleError
    levels = getattr(meta, "levels", None)
    if levels is None:
        return
    lo, hi = float(levels[0]), float(levels[-1])
    for i, rs in enumerate(style.sets):
        tr = rs.transfer
        if tr.space != "value":
            continue
        for j, p in enumerate(tr.primitives):
            path = f"sets[{i}].transfer.primitives[{j}]"
            xs = _values(p)
            field = ck.child(path, "value" if isinstance(p, Rectangle) else "vertices")
            if min(xs) < lo or max(xs) > hi:
                shown = ck.show(list(xs))
                ck.fail(
                    err,
                    f"{field} must lie in the volume's value range "
                    f"[{lo:g}, {hi:g}] (its histogram), got values {shown}",
                )


def _values(p: Primitive) -> tuple[float, ...]:
    """The primitive's coordinates on the value axis (a rectangle's ends, a triangle's vertices)."""
    return p.value if isinstance(p, Rectangle) else tuple(v[0] for v in p.vertices)


def value_spans(primitives: tuple[Primitive, ...]) -> list[tuple[float, float]]:
    """Closed value intervals (the transfer's space) outside which the 2-D TF is clear."""
    spans = (_values(p) for p in primitives if p.opacity > 0)
    return [(float(min(xs)), float(max(xs))) for xs in spans]


def mag_axis() -> np.ndarray:
    """``g_j`` of each table row: ``j / (MAG_ENTRIES - 1)``."""
    return np.arange(MAG_ENTRIES, dtype=np.float64) / (MAG_ENTRIES - 1)


def mag_entry(m: Any) -> Any:
    """The table row a magnitude byte ``m`` reads (corners): the nearest ``g_j`` to ``m / 255``."""
    return (np.asarray(m, np.int64) * (MAG_ENTRIES - 1) + 127) // 255


def mag_position(m: Any) -> Any:
    """Where a blended magnitude byte ``m`` (real) falls on the rows (interpolated)."""
    return np.asarray(m, np.float64) * ((MAG_ENTRIES - 1) / 255.0)


def _inside(p: Primitive, xx: np.ndarray, gg: np.ndarray) -> np.ndarray:
    """Bool, ``xx`` and ``gg`` broadcast: the closed primitive holds ``(xx, gg)``."""
    if isinstance(p, Rectangle):
        return np.asarray(
            (xx >= p.value[0]) & (xx <= p.value[1]) & (gg >= p.gradient[0]) & (gg <= p.gradient[1])
        )
    a, b, c = p.vertices
    e = [
        (q[0] - o[0]) * (gg - o[1]) - (q[1] - o[1]) * (xx - o[0])
        for o, q in ((a, b), (b, c), (c, a))
    ]
    pos = (e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)
    neg = (e[0] <= 0) & (e[1] <= 0) & (e[2] <= 0)
    return np.asarray(pos | neg)


def evaluate(primitives: tuple[Primitive, ...], x: np.ndarray, g: np.ndarray) -> np.ndarray:
    """RGBA ``(len(x), len(g), 4)`` float64 of the primitives composited at ``(x_i, g_j)``.

    Later primitives over earlier ones (premultiplied, then un-premultiplied);
    outside every primitive transparent black; where the composited opacity is
    0 inside some primitive, the colour of the last primitive holding the point.
    """
    x = np.asarray(x, np.float64)
    g = np.asarray(g, np.float64)
    return evaluate_at(primitives, x[:, None], g[None, :])


def evaluate_at(primitives: tuple[Primitive, ...], x: Any, g: Any) -> np.ndarray:
    """:func:`evaluate` at the points ``(x, g)`` (arrays that broadcast): RGBA ``(..., 4)``."""
    x, g = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(g, np.float64))
    rgb = np.zeros((*x.shape, 3))
    alpha = np.zeros(x.shape)
    flat = np.zeros((*x.shape, 3))
    for p in primitives:
        hit = _inside(p, x, g)
        a = p.opacity * hit
        colour = np.asarray(p.color, np.float64)
        rgb = colour * a[..., None] + rgb * (1.0 - a[..., None])
        alpha = a + alpha * (1.0 - a)
        flat = np.where(hit[..., None], colour, flat)
    out = np.zeros((*x.shape, 4))
    shown = alpha > 0
    out[..., :3] = np.where(shown[..., None], rgb / np.where(shown, alpha, 1.0)[..., None], flat)
    out[..., 3] = alpha
    return out


@functools.lru_cache(maxsize=32)
def tables(
    transfers: tuple[Any, ...], tf_bytes: bytes, levels_bytes: bytes
) -> tuple[np.ndarray, np.ndarray]:
    """``(tf, tf2d)`` of the enabled sets' transfers, float32, read-only.

    ``tf2d`` is ``(K, 256, MAG_ENTRIES, 4)``: a 2-D set's table, a 1-D set's
    256 entries (``tf_bytes``, the 1-D palette ``(K, 256, 4)`` float32) on
    every row. The returned ``tf`` is that palette with each 2-D set's entry
    ``i`` replaced by its row of greatest opacity, so its alpha is the
    maximum over all magnitudes: what empty-space skipping reads.
    """
    k = len(transfers)
    tf = np.frombuffer(tf_bytes, np.float32).reshape(k, 256, 4).copy()
    levels = np.frombuffer(levels_bytes, np.float64)
    tf2d = np.repeat(tf[:, :, None, :], MAG_ENTRIES, axis=2)
    for i, tr in enumerate(transfers):
        if not tr.primitives:
            continue
        x = np.arange(256.0) if tr.space == "index" else levels
        t = evaluate(tr.primitives, x, mag_axis()).astype(np.float32)
        tf2d[i] = t
        tf[i] = t[np.arange(256), np.argmax(t[:, :, 3], axis=1)]
    for a in (tf, tf2d):
        a.setflags(write=False)
    return tf, np.ascontiguousarray(tf2d)
