"""Depth halos (depth darkening): unsharp masking of the frame's depth (Luft et al. 2006).

One frame-wide style field, ``halo`` (docs/contract.md#depth-halos)::

    renderers: RGBA + depth per pixel (the first sample whose opacity is above
               ``threshold``; min over bricks, so split == unsplit)
        |  compositing carries the depth (min) with the RGBA (over)
        v
    the composited frame on the host --apply_halo--> darkened RGBA

:func:`apply_halo` is a screen-space pass over the whole frame: the depth,
normalised to the volume's bounding sphere (no hit: its far side), is
box-blurred over a ``(2 w + 1)^2`` window; where the blurred depth is nearer
than the pixel's own (the pixel lies behind something near it on screen), a
layer of ``color`` at opacity ``strength * min(1, (z - blur) / depth_scale)``
is put over the pixel. Elsewhere nothing changes, and ``w`` pixels from an
outline the darkening stops. Its cost does not depend on the worker count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.errors import UserError
from cluster.style import _check as ck

MAX_WIDTH = 64
FIELDS = ["enabled", "width", "strength", "depth_scale", "threshold", "color"]


@dataclass(frozen=True)
class Halo:
    """The ``halo`` field: dark bands behind near objects' outlines, ``width`` pixels wide.

    ``width`` (1..64 pixels at the view's full size; drafts scale it with
    their grid), ``strength`` in [0, 1] (the band's opacity at its darkest),
    ``depth_scale`` in (0, 1] (the depth step, as a fraction of the volume's
    bounding-sphere diameter, that darkens at full strength), ``threshold``
    in (0, 1) (a sample's opacity above which it is the pixel's depth) and
    ``color`` (the band's colour).
    """

    enabled: bool = False
    width: int = 6
    strength: float = 0.6
    depth_scale: float = 0.05
    threshold: float = 0.1
    color: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @staticmethod
    def parse(d: Any, path: str, err: type[UserError]) -> Halo:
        d = ck.mapping(d, path, err, FIELDS)
        base = Halo()
        c = ck.child
        return Halo(
            enabled=ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), err),
            width=ck.integer(d.get("width", base.width), c(path, "width"), err, 1, MAX_WIDTH),
            strength=ck.number(d.get("strength", base.strength), c(path, "strength"), err, 0, 1),
            depth_scale=ck.number(
                d.get("depth_scale", base.depth_scale), c(path, "depth_scale"), err, 0, 1, True
            ),
            threshold=ck.number(
                d.get("threshold", base.threshold), c(path, "threshold"), err, 0, 1, True, True
            ),
            color=ck.colour(d.get("color", base.color), c(path, "color"), err),
        )

    @property
    def hit_alpha(self) -> float:
        """The renderers' depth threshold: 0 (no depth) when the halo is off."""
        return self.threshold if self.enabled else 0.0


def halo_of(style: Any) -> Halo:
    """The :class:`Halo` of a style document (a ``Style`` or its dict; absent: off)."""
    if isinstance(style, dict):
        raw = style.get("halo")
        return Halo() if raw is None else Halo.parse(raw, "halo", UserError)
    return getattr(style, "halo", None) or Halo()


def band_width(halo: Halo, scale: float) -> int:
    """The band's width in pixels on a grid ``scale`` times the view's size (at least 1)."""
    return max(1, round(halo.width * float(scale)))


#: Depth steps per bounding-sphere diameter: the box sums add integers, exactly,
#: so a flat neighbourhood darkens nothing, whatever the order of the adds.
LEVELS = 4095


def _window_sums(q: np.ndarray, r: int) -> np.ndarray:
    """Sum of ``q`` (int32) over the ``(2 r + 1)^2`` window of each pixel, edges repeated.

    Running sums along each axis, then differences. On a very wide frame the
    running sums may wrap around in int32; the differences are still exact
    (modulo 2^32 arithmetic), since every window's sum fits.
    """
    h, w = q.shape
    c = np.empty((h + 2 * r + 1, w), np.int32)
    c[0] = 0
    c[1 : r + 1] = q[0]
    c[r + 1 : r + 1 + h] = q
    c[r + 1 + h :] = q[-1]
    np.cumsum(c, axis=0, out=c)
    rows = c[2 * r + 1 :] - c[:h]
    d = np.empty((h, w + 2 * r + 1), np.int32)
    d[:, 0] = 0
    d[:, 1 : r + 1] = rows[:, :1]
    d[:, r + 1 : r + 1 + w] = rows
    d[:, r + 1 + w :] = rows[:, -1:]
    np.cumsum(d, axis=1, out=d)
    out: np.ndarray = d[:, 2 * r + 1 :] - d[:, :w]
    return out


def quantised_depth(depth: np.ndarray, radius: float) -> np.ndarray:
    """Depth ``dot(p, forward)`` as ``round(z * LEVELS)``, ``z`` in [0, 1] over the
    bounding sphere (no hit: its far side, 1), int32."""
    z = np.asarray(depth, np.float32) * np.float32(0.5 / radius) + np.float32(0.5)
    np.nan_to_num(z, copy=False, posinf=1.0)
    np.clip(z, 0.0, 1.0, out=z)
    q: np.ndarray = np.rint(z * np.float32(LEVELS)).astype(np.int32)
    return q


def _opacity_part(
    depth: np.ndarray, radius: float, halo: Halo, scale: float
) -> tuple[int, int, np.ndarray] | None:
    """The halo's opacity over the part of the frame where it can be above 0.

    ``behind = z - mean(z)`` over the window: above 0 where the pixel lies
    behind what is near it on screen; the opacity is ``strength * min(1,
    behind / depth_scale)``. Beyond ``w`` pixels of every hit, ``z`` is 1
    all over the window: the part is the hits' bounding box grown by ``w``
    (whose edge rows and columns are then all 1 unless they are the frame's
    own, so repeating them gives the whole frame's sums). Returns ``(y0, x0,
    opacity)``, or None when no pixel has a depth.
    """
    r = band_width(halo, scale)
    hit = np.isfinite(depth)
    rows = np.flatnonzero(hit.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(hit.any(axis=0))
    h, w = depth.shape
    y0, y1 = max(int(rows[0]) - r, 0), min(int(rows[-1]) + 1 + r, h)
    x0, x1 = max(int(cols[0]) - r, 0), min(int(cols[-1]) + 1 + r, w)
    q = quantised_depth(depth[y0:y1, x0:x1], radius)
    n = (2 * r + 1) ** 2
    behind = _window_sums(q, r)
    np.subtract(q * np.int32(n), behind, out=behind)  # n * LEVELS * (z - mean), exactly
    np.maximum(behind, 0, out=behind)
    a = behind.astype(np.float32)
    a *= np.float32(halo.strength / (n * LEVELS * halo.depth_scale))
    np.minimum(a, np.float32(halo.strength), out=a)
    return y0, x0, a


def halo_opacity(depth: np.ndarray, radius: float, halo: Halo, scale: float = 1.0) -> np.ndarray:
    """The halo layer's opacity per pixel, ``(H, W)`` float32 (0 where nothing darkens)."""
    out = np.zeros(depth.shape, np.float32)
    part = _opacity_part(depth, radius, halo, scale)
    if part is not None:
        y0, x0, a = part
        out[y0 : y0 + a.shape[0], x0 : x0 + a.shape[1]] = a
    return out


def apply_halo(
    rgba: np.ndarray, depth: np.ndarray, radius: float, halo: Halo, scale: float = 1.0
) -> np.ndarray:
    """``rgba`` (H, W, 4 premultiplied) with the halo layer over it; a new float32 array.

    ``depth`` is the composited frame's ``(H, W)`` depth (``inf``: no hit),
    ``radius`` the volume's bounding-sphere radius, ``scale`` the frame's
    width over the view's (a draft's reduced grid).
    """
    out = np.array(rgba, np.float32)
    if depth.shape != out.shape[:2]:
        raise ValueError(f"halo: depth is {depth.shape}, the frame {out.shape[:2]}")
    part = _opacity_part(depth, radius, halo, scale)
    if part is None:
        return out
    y0, x0, a = part
    region = out[y0 : y0 + a.shape[0], x0 : x0 + a.shape[1]]
    keep = np.float32(1.0) - a
    # rgba (1 - a) + a [color, 1], a channel at a time (numpy's loops then run
    # along the rows, not over a pixel's 4 channels)
    for c, value in enumerate((*halo.color, 1.0)):
        channel = region[..., c]
        channel *= keep
        if value:
            channel += a * np.float32(value)
    return out


def frame_with_halo(
    rgba: np.ndarray, depth: np.ndarray | None, style: Any, radius: float, view_width: int
) -> np.ndarray:
    """A composited pass with its style's halo on (as is when it is off or has no depth).

    The host applies it to each pass after the gather and ``npr-cluster render``
    to each composited pass, before a still's passes are averaged: each pass's
    depth is a first hit under its own jitter, so the mean of the darkened
    passes is the halo's anti-aliased edge (a mean depth would have none at
    pixels that hit in some passes only). ``view_width``: the view's full
    width, so a draft's reduced grid gets a band as wide on screen.
    """
    halo = halo_of(style)
    if depth is None or not halo.enabled:
        return rgba
    return apply_halo(rgba, depth, radius, halo, rgba.shape[1] / float(view_width))
