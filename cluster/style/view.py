"""The typed, validated view document (docs/contract.md#view-document).

Like the style document: immutable, ``from_dict`` fills defaults and names
the field of anything wrong (:class:`ViewError`), ``to_dict`` writes every
field, ``patch`` applies an RFC 7386 merge patch and validates the result.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cluster.errors import UserError
from cluster.style import _check as ck
from cluster.style.json_docs import merge_patch, plain, read_json, write_json

MAX_IMAGE_SIDE = 4096
COORD_BOUND = 1000.0  # world-space coordinates of eye/center are within +-this
MAX_CLIP_PLANES = 6
CLIP_BOUND = 1e6  # |nx|, |ny|, |nz| and |d| of a clip plane are within this
#: Largest step index a view may name (the series' own count is checked by the host).
MAX_TIME_STEP = 1_000_000_000


class ViewError(UserError):
    """A view document (or patch) is invalid; the message names the field."""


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
    #: The step of a time series this view shows (docs/contract.md#time-series); 0 for 3-D.
    time: int = 0

    @classmethod
    def from_dict(cls, d: Any) -> View:
        V = ViewError
        names = [
            "eye",
            "center",
            "up",
            "projection",
            "ortho_height",
            "fov_y",
            "size",
            "clip",
            "time",
        ]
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
        time = ck.integer(d.get("time", base.time), "time", V, 0, MAX_TIME_STEP)
        args = (eye, center, up, projection, ortho_height, fov_y, size, clip, time)
        return cls(*args)  # type: ignore[arg-type]

    @classmethod
    def from_json(cls, path: str | Path) -> View:
        data = read_json(path, ViewError, "view")
        try:
            return cls.from_dict(data)
        except ViewError as exc:
            raise ViewError(f"view file {str(path)!r}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = plain(self)
        return doc

    def to_json(self, path: str | Path) -> None:
        write_json(self.to_dict(), path)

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
