"""Typed, validated style and view documents (docs/contract.md#style-document, #view-document).

Documents are immutable dataclasses. ``from_dict`` fills missing fields with
their defaults and rejects anything else that is wrong with a
:class:`StyleError` / :class:`ViewError` naming the field path and the value;
``to_dict`` writes every field explicitly, so ``from_dict(to_dict())`` is the
identity. ``patch`` applies an RFC 7386 merge patch and validates the result
(the original object is never changed). Field ranges and defaults are listed
in docs/style.md.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, ClassVar

from cluster.errors import UserError
from cluster.style import _check as ck

MAX_SETS = 8
#: Refinement passes of a still (``passes``): the range, and the default
#: chosen by measurement (docs/performance.md, "Refinement passes").
MAX_PASSES = 64
DEFAULT_PASSES = 3
MAX_IMAGE_SIDE = 4096
COORD_BOUND = 1000.0  # world-space coordinates of eye/center are within +-this
MAX_CLIP_PLANES = 6
CLIP_BOUND = 1e6  # |nx|, |ny|, |nz| and |d| of a clip plane are within this


class StyleError(UserError):
    """A style document (or patch) is invalid; the message names the field."""


class ViewError(UserError):
    """A view document (or patch) is invalid; the message names the field."""


def merge_patch(target: Any, patch: Any) -> Any:
    """RFC 7386 JSON merge patch; returns a new value and leaves both inputs alone.

    An object patch merges key by key, ``null`` deletes a key, and anything
    else (arrays included) replaces the target wholesale.
    """
    if not isinstance(patch, Mapping):
        return copy.deepcopy(patch)
    result = dict(target) if isinstance(target, Mapping) else {}
    for key, value in patch.items():
        if value is None:
            result.pop(key, None)
        else:
            result[key] = merge_patch(result.get(key), value)
    return {k: copy.deepcopy(v) for k, v in result.items()}


def _plain(value: Any) -> Any:
    """Dataclasses and tuples to JSON-ready dicts and lists."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def _read_json(path: str | Path, err: type[UserError], what: str) -> Any:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise err(f"{what} file {str(p)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise err(f"{what} file {str(p)!r} cannot be read: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise err(
            f"{what} file {str(p)!r} is not valid JSON: {exc.msg} "
            f"at line {exc.lineno} column {exc.colno}"
        ) from None


def _write_json(data: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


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


@dataclass(frozen=True)
class Transfer:
    """``TF_k``: RGBA over data values (``space="value"``) or indices 0..255."""

    space: str = "index"
    points: tuple[tuple[float, ...], ...] = DEFAULT_TF_POINTS

    @staticmethod
    def parse(d: Any, path: str) -> Transfer:
        d = ck.mapping(d, path, E, ["space", "points"])
        space = None
        if "space" in d:
            space = ck.choice(d["space"], ck.child(path, "space"), E, ["value", "index"])
        if "points" not in d:
            if space == "value":
                ck.fail(E, f"{ck.child(path, 'points')} is required when space is 'value'")
            return Transfer()
        space = space or "value"
        x_range = (0.0, 255.0) if space == "index" else None
        note = "" if space == "value" else "(index space, 0..255)"
        pts = ck.control_points(d["points"], ck.child(path, "points"), E, 5, x_range, (0, 1), note)
        return Transfer(space, pts)


DEFAULT_TONE_KEYS = ((-1.0, 0.25, 0.3, 0.6), (1.0, 1.0, 0.85, 0.5))


@dataclass(frozen=True)
class Tone:
    """``Tone_k(N.L)``: key colours over ``N.L`` in [-1, 1]."""

    enabled: bool = True
    keys: tuple[tuple[float, ...], ...] = DEFAULT_TONE_KEYS

    @staticmethod
    def parse(d: Any, path: str) -> Tone:
        d = ck.mapping(d, path, E, ["enabled", "keys"])
        out = Tone()
        if "enabled" in d:
            out = Tone(ck.boolean(d["enabled"], ck.child(path, "enabled"), E), out.keys)
        if "keys" in d:
            keys = ck.control_points(d["keys"], ck.child(path, "keys"), E, 4, (-1, 1), (0, 1))
            out = Tone(out.enabled, keys)
        return out


@dataclass(frozen=True)
class Silhouette:
    """``Sil_k(|N.V|)`` = opacity up to ``width``, linear fade to 0 over ``fade``."""

    enabled: bool = True
    width: float = 0.2
    fade: float = 0.2
    opacity: float = 1.0
    color: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @staticmethod
    def parse(d: Any, path: str) -> Silhouette:
        d = ck.mapping(d, path, E, ["enabled", "width", "fade", "opacity", "color"])
        base = Silhouette()
        c = ck.child
        return Silhouette(
            enabled=ck.boolean(d.get("enabled", base.enabled), c(path, "enabled"), E),
            width=ck.number(d.get("width", base.width), c(path, "width"), E, 0, 1),
            fade=ck.number(d.get("fade", base.fade), c(path, "fade"), E, 0, 1),
            opacity=ck.number(d.get("opacity", base.opacity), c(path, "opacity"), E, 0, 1),
            color=ck.colour(d.get("color", base.color), c(path, "color"), E),
        )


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

    # Each part class has ``parse(d, path)`` and a no-argument default.
    _PARTS: ClassVar[dict[str, Any]] = {
        "transfer": Transfer,
        "tone": Tone,
        "silhouette": Silhouette,
        "specular": Specular,
        "gradient": Gradient,
        "position": Position,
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

    @classmethod
    def from_dict(cls, d: Any) -> Style:
        names = ["background", "light", "sampling", "depth_cue", "sets", "passes"]
        d = ck.mapping(d, "", E, names)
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
        return cls(background, light, sampling, depth, sets, passes)

    @classmethod
    def from_json(cls, path: str | Path) -> Style:
        data = _read_json(path, StyleError, "style")
        try:
            return cls.from_dict(data)
        except StyleError as exc:
            raise StyleError(f"style file {str(path)!r}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = _plain(self)
        return doc

    def to_json(self, path: str | Path) -> None:
        _write_json(self.to_dict(), path)

    def patch(self, d: Any) -> Style:
        """A new style: this one with the RFC 7386 merge patch ``d`` applied."""
        if not isinstance(d, Mapping):
            raise StyleError(f"style patch must be an object, got {ck.show(d)}")
        return Style.from_dict(merge_patch(self.to_dict(), d))

    @property
    def enabled_sets(self) -> tuple[RenderSet, ...]:
        return tuple(s for s in self.sets if s.enabled)


# ---------------------------------------------------------------------- view


def _clip_planes(value: Any) -> tuple[tuple[float, float, float, float], ...]:
    """``clip``: up to 6 planes ``[nx, ny, nz, d]`` with a non-zero normal."""
    items = ck.array(value, "clip", ViewError, max_len=MAX_CLIP_PLANES)
    out: list[Any] = []
    for i, item in enumerate(items):
        path = f"clip[{i}]"
        plane = ck.vector(item, path, ViewError, 4, -CLIP_BOUND, CLIP_BOUND)
        if math.sqrt(sum(c * c for c in plane[:3])) < 1e-9:
            raise ViewError(f"{path} normal must be non-zero, got {ck.show(list(plane))}")
        out.append(plane)
    return tuple(out)


@dataclass(frozen=True)
class View:
    """Camera document (docs/contract.md#view-document); world-space eye, center and up."""

    eye: tuple[float, float, float] = (0.0, 0.0, 3.0)
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    projection: str = "orthographic"
    ortho_height: float = 1.2
    fov_y: float = 30.0
    size: tuple[int, int] = (512, 512)
    #: Planes ``(nx, ny, nz, d)``, world space: samples with ``n . p <= d`` are kept.
    clip: tuple[tuple[float, float, float, float], ...] = ()

    @classmethod
    def from_dict(cls, d: Any) -> View:
        V = ViewError
        names = ["eye", "center", "up", "projection", "ortho_height", "fov_y", "size", "clip"]
        d = ck.mapping(d, "", V, names)
        base = cls()
        eye = ck.vector(d.get("eye", base.eye), "eye", V, 3, -COORD_BOUND, COORD_BOUND)
        center = ck.vector(d.get("center", base.center), "center", V, 3, -COORD_BOUND, COORD_BOUND)
        up = ck.nonzero_vector(d.get("up", base.up), "up", V, 1e6)
        projection = ck.choice(
            d.get("projection", base.projection), "projection", V, ["orthographic", "perspective"]
        )
        ortho_height = ck.number(
            d.get("ortho_height", base.ortho_height), "ortho_height", V, 0, 100, lo_open=True
        )
        fov_y = ck.number(d.get("fov_y", base.fov_y), "fov_y", V, 1, 170)
        size_raw = ck.array(d.get("size", base.size), "size", V, length=2)
        size = tuple(
            ck.integer(v, f"size[{i}]", V, 1, MAX_IMAGE_SIDE) for i, v in enumerate(size_raw)
        )
        fwd = [c - e for c, e in zip(center, eye, strict=True)]
        dist = math.sqrt(sum(v * v for v in fwd))
        if dist < 1e-6:
            raise ViewError(f"eye must differ from center, both are {ck.show(list(eye))}")
        fwd = [v / dist for v in fwd]
        up_len = math.sqrt(sum(v * v for v in up))
        cos = abs(sum(a * b for a, b in zip(fwd, up, strict=True))) / up_len
        if cos > 1 - 1e-6:
            raise ViewError(
                f"up must not be parallel to the view direction (center - eye), "
                f"got up {ck.show(list(up))}"
            )
        clip = _clip_planes(d.get("clip", base.clip))
        args = (eye, center, up, projection, ortho_height, fov_y, size, clip)
        return cls(*args)  # type: ignore[arg-type]

    @classmethod
    def from_json(cls, path: str | Path) -> View:
        data = _read_json(path, ViewError, "view")
        try:
            return cls.from_dict(data)
        except ViewError as exc:
            raise ViewError(f"view file {str(path)!r}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = _plain(self)
        return doc

    def to_json(self, path: str | Path) -> None:
        _write_json(self.to_dict(), path)

    def patch(self, d: Any) -> View:
        """A new view: this one with the RFC 7386 merge patch ``d`` applied."""
        if not isinstance(d, Mapping):
            raise ViewError(f"view patch must be an object, got {ck.show(d)}")
        return View.from_dict(merge_patch(self.to_dict(), d))

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]
