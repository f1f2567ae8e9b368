"""The typed, validated style document (docs/contract.md#style-document).

Documents are immutable dataclasses. ``from_dict`` fills missing fields with
their defaults and rejects anything else that is wrong with a
:class:`StyleError` / :class:`ViewError` naming the field path and the value;
``to_dict`` writes every field explicitly, so ``from_dict(to_dict())`` is the
identity. ``patch`` applies an RFC 7386 merge patch and validates the result
(the original object is never changed). Field ranges and defaults are listed
in docs/style.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from cluster.style import _check as ck
from cluster.style.errors import StyleError as StyleError
from cluster.style.halo import Halo
from cluster.style.json_docs import merge_patch, plain, read_json, write_json
from cluster.style.spheres import LitSphere
from cluster.style.transfer2d import Primitive, parse_primitives

MAX_SETS = 8
#: How a sample is classified (docs/contract.md#classification): ``corners`` applies
#: the palettes at the 8 texel neighbours and blends the results (the paper's
#: paletted textures); ``interpolated`` blends the texel data first and classifies
#: the blended value and normal once. The default was chosen by measurement
#: (docs/performance.md, "Classification").
CLASSIFICATIONS = ("corners", "interpolated")
DEFAULT_CLASSIFICATION = "corners"
#: Refinement passes of a still (``passes``): the range, and the default
#: chosen by measurement (docs/performance.md, "Refinement passes").
MAX_PASSES = 64
DEFAULT_PASSES = 3


# --------------------------------------------------------------------- style

E = StyleError

#: Default transfer function, in index space (0..255) so that it works on any
#: volume: transparent low indices (background), a faint ramp for the middle
#: and opaque-ish material at the top of the quantised range.
DEFAULT_TF_POINTS: tuple[tuple[float, ...], ...] = (
    (0.0, 1.0, 1.0, 1.0, 0.0),
    (40.0, 0.9, 0.8, 0.7, 0.0),
    (128.0, 0.95, 0.85, 0.75, 0.03),
    (255.0, 1.0, 1.0, 1.0, 0.4),
)


_CLEAR: tuple[tuple[float, ...], ...] = ((0.0, 0.0, 0.0, 0.0, 0.0),)


@dataclass(frozen=True)
class Transfer:
    """``TF_k``: RGBA over data values (``space="value"``) or indices 0..255."""

    space: str = "index"
    points: tuple[tuple[float, ...], ...] = DEFAULT_TF_POINTS
    #: A 2-D transfer function over (value, gradient magnitude) that replaces
    #: ``points`` when not empty (:mod:`cluster.style.transfer2d`).
    primitives: tuple[Primitive, ...] = ()

    @staticmethod
    def parse(d: Any, path: str) -> Transfer:
        d = ck.mapping(d, path, E, ["space", "points", "primitives"])
        space = None
        if "space" in d:
            space = ck.choice(d["space"], ck.child(path, "space"), E, ["value", "index"])
        raw = d.get("primitives")
        two_d = raw is not None and raw != []
        if "points" not in d and not two_d:
            if space == "value":
                ck.fail(E, f"{ck.child(path, 'points')} is required when space is 'value'")
            return Transfer()
        space = space or "value"
        prims = parse_primitives(raw, ck.child(path, "primitives"), E, space)
        if "points" not in d:
            # (points are ignored beside primitives; one transparent point stands in)
            return Transfer(space, DEFAULT_TF_POINTS if space == "index" else _CLEAR, prims)
        x_range = (0.0, 255.0) if space == "index" else None
        note = "" if space == "value" else "(index space, 0..255)"
        pts = ck.control_points(d["points"], ck.child(path, "points"), E, 5, x_range, (0, 1), note)
        return Transfer(space, pts, prims)


DEFAULT_TONE_KEYS = ((-1.0, 0.25, 0.3, 0.6), (1.0, 1.0, 0.85, 0.5))


@dataclass(frozen=True)
class Tone:
    """``Tone_k(N.L)``: key colours over ``N.L`` in [-1, 1], optionally in toon bands.

    ``bands`` k (0 = off, else 2..32) quantises the curve: band ``b`` covers
    ``N.L`` in ``[-1 + 2b/k, -1 + 2(b+1)/k)`` at the keys' value at its centre;
    ``band_smooth`` in [0, 1) ramps linearly between neighbouring levels over
    that fraction of a band, centred on each edge (0 = hard edges).
    """

    enabled: bool = True
    keys: tuple[tuple[float, ...], ...] = DEFAULT_TONE_KEYS
    bands: int = 0
    band_smooth: float = 0.0

    @staticmethod
    def parse(d: Any, path: str) -> Tone:
        d = ck.mapping(d, path, E, ["enabled", "keys", "bands", "band_smooth"])
        c = ck.child
        keys: tuple[tuple[float, ...], ...] = DEFAULT_TONE_KEYS
        enabled, bands, smooth = Tone.enabled, 0, 0.0
        if "enabled" in d:
            enabled = ck.boolean(d["enabled"], c(path, "enabled"), E)
        if "keys" in d:
            keys = ck.control_points(d["keys"], c(path, "keys"), E, 4, (-1, 1), (0, 1))
        raw = d.get("bands")
        if raw is not None and (isinstance(raw, bool) or raw != 0):  # null and 0: off
            bands = ck.integer(raw, c(path, "bands"), E, MIN_BANDS, MAX_BANDS)
        if "band_smooth" in d:
            smooth = ck.number(d["band_smooth"], c(path, "band_smooth"), E, 0, 1, hi_open=True)
        return Tone(enabled, keys, bands, smooth)

    @property
    def curve(self) -> tuple[tuple[float, ...], ...]:
        """The control points every renderer evaluates: ``keys``, or their bands."""
        return self.keys if not self.bands else banded(self.keys, self.bands, self.band_smooth)


MIN_BANDS, MAX_BANDS = 2, 32


def _at(keys: tuple[tuple[float, ...], ...], x: float) -> tuple[float, ...]:
    """The piecewise-linear ``keys`` at ``x`` (clamped ends, right-hand value at a step)."""
    if x < keys[0][0]:
        return keys[0][1:]
    for a, b in zip(keys, keys[1:], strict=False):
        if a[0] <= x < b[0]:
            w = (x - a[0]) / (b[0] - a[0])
            return tuple(p + w * (q - p) for p, q in zip(a[1:], b[1:], strict=True))
    return keys[-1][1:]


def banded(
    keys: tuple[tuple[float, ...], ...], bands: int, smooth: float
) -> tuple[tuple[float, ...], ...]:
    """``keys`` quantised into ``bands`` levels over [-1, 1] (see :class:`Tone`).

    Hard edges are zero-width steps (the upper band's level at the edge
    itself); ``smooth`` > 0 turns each into a ramp ``smooth * 2 / bands`` wide.
    """
    width = 2.0 / bands
    half = 0.5 * smooth * width
    out: list[tuple[float, ...]] = []
    for b in range(bands):
        lo, hi = -1.0 + b * width, -1.0 + (b + 1) * width
        level = _at(keys, -1.0 + (2 * b + 1) / bands)
        out.append((lo + half if b else lo, *level))
        out.append((hi - half if b < bands - 1 else hi, *level))
    return tuple(out)


@dataclass(frozen=True)
class Silhouette:
    """``Sil_k(|N.V|)`` = opacity up to ``width``, linear fade to 0 over ``fade``.

    ``thickness`` T (pixels; None = off) draws curvature-controlled contours
    instead: the width at each sample follows the normal curvature along the
    view, so lines are T pixels wide on screen, and ``fade`` is read in pixels
    (docs/contract.md#curvature-contours).
    """

    enabled: bool = True
    width: float = 0.2
    fade: float = 0.2
    opacity: float = 1.0
    color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thickness: float | None = None

    @staticmethod
    def parse(d: Any, path: str) -> Silhouette:
        keys = ["enabled", "width", "fade", "opacity", "color", "thickness"]
        d = ck.mapping(d, path, E, keys)
        base = Silhouette()
        c = ck.child
        raw = d.get("thickness")
        thickness = None
        if raw is not None:
            thickness = ck.number(raw, c(path, "thickness"), E, 0, MAX_THICKNESS, lo_open=True)
        return Silhouette(
            enabled=ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), E),
            width=ck.number(d.get("width", base.width), c(path, "width"), E, 0, 1),
            fade=ck.number(d.get("fade", base.fade), c(path, "fade"), E, 0, 1),
            opacity=ck.number(d.get("opacity", base.opacity), c(path, "opacity"), E, 0, 1),
            color=ck.colour(d.get("color", base.color), c(path, "color"), E),
            thickness=thickness,
        )


#: The largest contour thickness, in pixels.
MAX_THICKNESS = 64.0


@dataclass(frozen=True)
class Specular:
    """``Spec_k(N.H)`` = strength * max(0, N.H)^shininess * color."""

    enabled: bool = True
    strength: float = 0.4
    shininess: float = 24.0
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)

    @staticmethod
    def parse(d: Any, path: str) -> Specular:
        d = ck.mapping(d, path, E, ["enabled", "strength", "shininess", "color"])
        base = Specular()
        c = ck.child
        return Specular(
            enabled=ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), E),
            strength=ck.number(d.get("strength", base.strength), c(path, "strength"), E, 0, 2),
            shininess=ck.number(
                d.get("shininess", base.shininess), c(path, "shininess"), E, 1, 512
            ),
            color=ck.colour(d.get("color", base.color), c(path, "color"), E),
        )


DEFAULT_G_TONE = ((0.0, 1.0), (1.0, 1.0))
DEFAULT_G_OUTLINE = ((0.0, 0.0), (0.15, 1.0), (1.0, 1.0))


@dataclass(frozen=True)
class Gradient:
    """``G1_k`` (``tone``, pass 1) and ``G2_k`` (``outline``, pass 2) over magnitude."""

    enabled: bool = True
    tone: tuple[tuple[float, ...], ...] = DEFAULT_G_TONE
    outline: tuple[tuple[float, ...], ...] = DEFAULT_G_OUTLINE

    @staticmethod
    def parse(d: Any, path: str) -> Gradient:
        d = ck.mapping(d, path, E, ["enabled", "tone", "outline"])
        base = Gradient()
        c = ck.child
        enabled = ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), E)
        tone = base.tone
        if "tone" in d:
            tone = ck.control_points(d["tone"], c(path, "tone"), E, 2, (0, 1), (0, 4))
        outline = base.outline
        if "outline" in d:
            outline = ck.control_points(d["outline"], c(path, "outline"), E, 2, (0, 1), (0, 4))
        return Gradient(enabled, tone, outline)


DEFAULT_POS_POINTS = ((0.0, 1.0, 1.0, 1.0, 0.2), (1.0, 1.0, 1.0, 1.0, 1.0))


@dataclass(frozen=True)
class Position:
    """``Pos_k(u)``: RGBA over ``u`` along ``axis`` in world (object) or view space."""

    enabled: bool = False
    space: str = "view"
    axis: tuple[float, float, float] = (0.0, 0.0, -1.0)
    points: tuple[tuple[float, ...], ...] = DEFAULT_POS_POINTS

    @staticmethod
    def parse(d: Any, path: str) -> Position:
        d = ck.mapping(d, path, E, ["enabled", "space", "axis", "points"])
        base = Position()
        c = ck.child
        enabled = ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), E)
        space = ck.choice(d.get("space", base.space), c(path, "space"), E, ["view", "object"])
        axis = base.axis
        if "axis" in d:
            raw = ck.nonzero_vector(d["axis"], c(path, "axis"), E, 1e6)
            norm = math.sqrt(sum(v * v for v in raw))
            axis = tuple(v / norm for v in raw)  # type: ignore[assignment]
        points = base.points
        if "points" in d:
            points = ck.control_points(d["points"], c(path, "points"), E, 5, (0, 1), (0, 1))
        return Position(enabled, space, axis, points)


@dataclass(frozen=True)
class RenderSet:
    """One rendering set: a transfer function with its own NPR parameters."""

    name: str = "set1"
    enabled: bool = True
    transfer: Transfer = field(default_factory=Transfer)
    tone: Tone = field(default_factory=Tone)
    silhouette: Silhouette = field(default_factory=Silhouette)
    specular: Specular = field(default_factory=Specular)
    gradient: Gradient = field(default_factory=Gradient)
    position: Position = field(default_factory=Position)
    lit_sphere: LitSphere = field(default_factory=LitSphere)

    # Each part class has ``parse(d, path)`` and a no-argument default.
    _PARTS: ClassVar[dict[str, Any]] = {
        "transfer": Transfer,
        "tone": Tone,
        "silhouette": Silhouette,
        "specular": Specular,
        "gradient": Gradient,
        "position": Position,
        "lit_sphere": LitSphere,
    }

    @staticmethod
    def parse(d: Any, path: str, index: int) -> RenderSet:
        parts = RenderSet._PARTS
        d = ck.mapping(d, path, E, ["name", "enabled", *parts])
        name = ck.string(d.get("name", f"set{index + 1}"), ck.child(path, "name"), E)
        enabled = ck.boolean(d.get("enabled", True), ck.child(path, "enabled"), E)
        kw = {
            key: cls.parse(d[key], ck.child(path, key)) if key in d else cls()
            for key, cls in parts.items()
        }
        return RenderSet(name=name, enabled=enabled, **kw)


@dataclass(frozen=True)
class DepthCue:
    """``D(z) = lerp(near, far, z)``; disabled means D = 1."""

    enabled: bool = True
    near: tuple[float, float, float] = (1.0, 0.95, 0.85)
    far: tuple[float, float, float] = (0.55, 0.65, 1.0)

    @staticmethod
    def parse(d: Any, path: str) -> DepthCue:
        d = ck.mapping(d, path, E, ["enabled", "near", "far"])
        base = DepthCue()
        c = ck.child
        return DepthCue(
            enabled=ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), E),
            near=ck.colour(d.get("near", base.near), c(path, "near"), E),
            far=ck.colour(d.get("far", base.far), c(path, "far"), E),
        )


@dataclass(frozen=True)
class Style:
    """The whole style document (docs/contract.md#style-document)."""

    background: tuple[float, float, float] = (1.0, 1.0, 1.0)
    light: tuple[float, float, float] = (-0.4, 0.5, 1.0)
    sampling: float = 1.0
    depth_cue: DepthCue = field(default_factory=DepthCue)
    sets: tuple[RenderSet, ...] = (RenderSet(),)
    passes: int = DEFAULT_PASSES
    classification: str = DEFAULT_CLASSIFICATION
    halo: Halo = field(default_factory=Halo)  # frame-wide (cluster.style.halo)

    @classmethod
    def from_dict(cls, d: Any) -> Style:
        names = ["background", "light", "sampling", "depth_cue", "sets", "passes", "classification"]
        d = ck.mapping(d, "", E, [*names, "halo"])
        base = cls()
        background = ck.colour(d.get("background", base.background), "background", E)
        light = base.light
        if "light" in d:
            light = ck.nonzero_vector(d["light"], "light", E, 1e6)  # type: ignore[assignment]
        sampling = ck.number(d.get("sampling", base.sampling), "sampling", E, 0.1, 8)
        depth = DepthCue.parse(d["depth_cue"], "depth_cue") if "depth_cue" in d else DepthCue()
        sets = base.sets
        if "sets" in d:
            items = ck.array(d["sets"], "sets", E, min_len=1, max_len=MAX_SETS)
            sets = tuple(RenderSet.parse(s, f"sets[{i}]", i) for i, s in enumerate(items))
        passes = ck.integer(d.get("passes", base.passes), "passes", E, 1, MAX_PASSES)
        classification = ck.choice(
            d.get("classification", base.classification), "classification", E, CLASSIFICATIONS
        )
        halo = Halo.parse(d["halo"], "halo", E) if "halo" in d else Halo()
        return cls(background, light, sampling, depth, sets, passes, classification, halo)

    @classmethod
    def from_json(cls, path: str | Path) -> Style:
        data = read_json(path, StyleError, "style")
        try:
            return cls.from_dict(data)
        except StyleError as exc:
            raise StyleError(f"style file {str(path)!r}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = plain(self)
        return doc

    def to_json(self, path: str | Path) -> None:
        write_json(self.to_dict(), path)

    def patch(self, d: Any) -> Style:
        """A new style: this one with the RFC 7386 merge patch ``d`` applied."""
        if not isinstance(d, Mapping):
            raise StyleError(f"style patch must be an object, got {ck.show(d)}")
        return Style.from_dict(merge_patch(self.to_dict(), d))

    @property
    def enabled_sets(self) -> tuple[RenderSet, ...]:
        return tuple(s for s in self.sets if s.enabled)
