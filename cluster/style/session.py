"""The session document (docs/contract.md#session-document): style, view and time in one.

A session is what a viewer shows: the style, the view (camera, size and clip
planes) and, reserved for time series, the time step. ``volume`` names the
volume it was made on (:class:`VolumeId`), so a session opened on another
volume is noticed; :func:`fit` says what of it applies there. Immutable,
``from_dict`` fills defaults and names the field of anything wrong
(:class:`SessionError`), ``to_dict`` writes every field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cluster.errors import UserError
from cluster.style import _check as ck
from cluster.style.document import Style
from cluster.style.json_docs import read_json, write_json
from cluster.style.view import MAX_TIME_STEP, View

FORMAT = "npr-cluster-session"
VERSION = 1
MAX_NAME_CHARS = 4096


class SessionError(UserError):
    """A session document is invalid; the message names the field."""


def _plain_floats(values: Any) -> list[float]:
    return [float(v) for v in values]


def volume_id(meta: Any) -> str:
    """A short fingerprint of a volume's data: its shape, spacing, type, range and histogram.

    ``meta`` is a :class:`~cluster.volume.VolumeMeta` or the ``volume`` map of a
    hello reply (which carries the same fields). The same input gives the same
    id whatever the worker count or brick size it was prepared for.
    """

    def get(key: str) -> Any:
        return meta[key] if isinstance(meta, Mapping) else getattr(meta, key)

    data = {
        "shape_zyx": [int(v) for v in get("shape_zyx")],
        "spacing_zyx": _plain_floats(get("spacing_zyx")),
        "dtype": str(get("dtype")),
        "value_range": _plain_floats(get("value_range")),
        "histogram": [int(v) for v in get("histogram")],
    }
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class VolumeId:
    """Which volume a session was made on: ``id`` decides, the rest is for people."""

    id: str
    name: str = ""
    source: str = ""
    shape_zyx: tuple[int, int, int] | None = None
    #: The world box (longest side 1): a view's camera and clip planes mean the
    #: same place on every volume with this box.
    world_size_xyz: tuple[float, float, float] | None = None

    @classmethod
    def of(cls, meta: Any) -> VolumeId:
        """The identity of a VolumeMeta (or a hello's ``volume`` map)."""

        def get(key: str, default: Any = None) -> Any:
            if isinstance(meta, Mapping):
                return meta.get(key, default)
            return getattr(meta, key, default)

        world = get("world_size_xyz")
        return cls(
            id=volume_id(meta),
            name=str(get("name", "") or ""),
            source=str(get("source", "") or ""),
            shape_zyx=tuple(int(v) for v in get("shape_zyx")),  # type: ignore[arg-type]
            world_size_xyz=None if world is None else tuple(_plain_floats(world)),  # type: ignore[arg-type]
        )

    @classmethod
    def from_dict(cls, d: Any) -> VolumeId:
        E = SessionError
        d = ck.mapping(d, "volume", E, ["id", "name", "source", "shape_zyx", "world_size_xyz"])
        if "id" not in d:
            raise SessionError("volume.id is missing (the volume's fingerprint)")
        vid = ck.string(d["id"], "volume.id", E, 64)
        name = ck.string(d.get("name", ""), "volume.name", E, MAX_NAME_CHARS)
        source = ck.string(d.get("source", ""), "volume.source", E, MAX_NAME_CHARS)
        shape = None
        if d.get("shape_zyx") is not None:
            items = ck.array(d["shape_zyx"], "volume.shape_zyx", E, length=3)
            shape = tuple(
                ck.integer(v, f"volume.shape_zyx[{i}]", E, 1, 1 << 31) for i, v in enumerate(items)
            )
        world = None
        if d.get("world_size_xyz") is not None:
            world = ck.vector(d["world_size_xyz"], "volume.world_size_xyz", E, 3, 0, 1e6)
            if min(world) <= 0:
                raise SessionError(
                    f"volume.world_size_xyz must be positive, got {ck.show(list(world))}"
                )
        return cls(vid, name, source, shape, world)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"id": self.id, "name": self.name, "source": self.source}
        if self.shape_zyx is not None:
            doc["shape_zyx"] = list(self.shape_zyx)
        if self.world_size_xyz is not None:
            doc["world_size_xyz"] = list(self.world_size_xyz)
        return doc

    def describe(self) -> str:
        """``'name' (X x Y x Z)`` for messages."""
        shape = "" if self.shape_zyx is None else " ({}x{}x{})".format(*self.shape_zyx[::-1])
        return f"{self.name or self.id!r}{shape}"

    def same_box(self, other: VolumeId) -> bool:
        a, b = self.world_size_xyz, other.world_size_xyz
        return (
            a is not None
            and b is not None
            and all(math.isclose(x, y, rel_tol=1e-6) for x, y in zip(a, b, strict=True))
        )


@dataclass(frozen=True)
class Session:
    """Style + view (its ``time``: the step of a time series) of one picture, and its volume."""

    view: View = field(default_factory=View)
    style: Style = field(default_factory=Style)
    volume: VolumeId | None = None
    #: The step of a time series as the document gave it (None: not given); the
    #: view's ``time`` is the same step, which is what renderers read.
    time: int | None = None

    @classmethod
    def from_dict(cls, d: Any) -> Session:
        E = SessionError
        if not isinstance(d, Mapping):
            raise SessionError(f"a session must be a JSON object, got {ck.show(d)}")
        if d.get("format") != FORMAT:  # first: a style or view file says so, not its fields
            raise SessionError(
                f"format must be {FORMAT!r} (a session document), got {ck.show(d.get('format'))}"
            )
        d = ck.mapping(d, "", E, ["format", "version", "volume", "view", "style", "time"])
        version = d.get("version")
        if isinstance(version, bool) or version != VERSION:
            raise SessionError(
                f"version must be {VERSION} (this program reads session version {VERSION}), "
                f"got {ck.show(version)}"
            )
        volume = None if d.get("volume") is None else VolumeId.from_dict(d["volume"])
        try:
            view = View.from_dict(d.get("view", {}))
        except UserError as exc:
            raise SessionError(f"view: {exc}") from None
        try:
            style = Style.from_dict(d.get("style", {}))
        except UserError as exc:
            raise SessionError(f"style: {exc}") from None
        except (TypeError, ValueError, RecursionError) as exc:
            raise SessionError(f"style: rejected ({exc})") from None
        time = None
        if d.get("time") is not None:
            time = ck.integer(d["time"], "time", E, 0, MAX_TIME_STEP)
            given = isinstance(d.get("view"), Mapping) and "time" in d["view"]
            if given and view.time != time:
                raise SessionError(
                    f"time {time} differs from view.time {view.time} (give one, or the same step)"
                )
            view = dataclasses.replace(view, time=time)
        return cls(view, style, volume, time)

    @classmethod
    def from_json(cls, path: str | Path) -> Session:
        data = read_json(path, SessionError, "session")
        try:
            return cls.from_dict(data)
        except SessionError as exc:
            raise SessionError(f"session file {str(path)!r}: {exc}") from None

    @classmethod
    def from_text(cls, text: str, what: str = "session") -> Session:
        """From JSON text (a saved file's contents, a link's decoded fragment)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SessionError(
                f"{what} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
            ) from None
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if self.volume is not None:
            doc["volume"] = self.volume.to_dict()
        doc["view"] = self.view.to_dict()
        doc["style"] = self.style.to_dict()
        if self.time is not None:
            doc["time"] = self.time
        return doc

    def to_json(self, path: str | Path) -> None:
        write_json(self.to_dict(), path)


@dataclass(frozen=True)
class Fitted:
    """What of a session applies to a volume (:func:`fit`)."""

    view: View
    style: Style
    #: One line saying what was left out and why; empty when everything applied.
    note: str = ""


def fit(session: Session, volume: VolumeId | None, view: View, style: Style) -> Fitted:
    """The view and style to show when ``session`` opens on ``volume``.

    The current ``view`` and ``style`` stand in for what does not fit. A session
    without a volume, or for this one, applies whole. On another volume the
    style applies (a look, in data values or quantised indices: the note says
    so); the view (camera, clip planes) applies only when both volumes have the
    same world box, since its positions are places in that box. The size is the
    session's either way.
    """
    mine = session.volume
    if mine is None or volume is None or mine.id == volume.id:
        return Fitted(session.view, session.style)
    said = f"this session is for volume {mine.describe()}, not {volume.describe()}"
    if mine.same_box(volume):
        return Fitted(session.view, session.style, f"{said}: loaded it all (the same box)")
    kept = View.from_dict({**view.to_dict(), "size": list(session.view.size)})
    note = f"{said}: loaded its style; kept the camera and clip planes (another box)"
    return Fitted(kept, session.style, note)
