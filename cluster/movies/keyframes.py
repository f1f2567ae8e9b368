"""Keyframe animations: ``[{"t": seconds, "view": {...}, "style": {...}}, ...]``.

Each key's ``view`` and ``style`` are merge patches over the previous key's
(the first key's over the base view and style), so a key names only what
changes. Between two keys the camera turns about its centre: the camera's
orientation (forward, up) is interpolated by quaternion slerp, the distance to
the centre and the centre itself linearly, so the eye moves on an arc, never
on the chord through the volume. Every other number (colours included, which
are lists of numbers) is interpolated linearly, integers rounded; anything
else (strings, booleans, lists whose length changes) holds the earlier key's
value until the next key.

A key's view may give ``time``, beside the camera: the step of a prepared time
series (an integer >= 0). A key without it keeps the previous key's step (the
first key: the base step). Between keys the step is interpolated linearly and
rounded to the nearest step, halves up, so every frame shows exactly one step.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError
from cluster.style import Style, StyleError, View, ViewError, merge_patch

MAX_KEYS = 10_000
MAX_SECONDS = 3600.0
CAMERA_FIELDS = ("eye", "center", "up")
TIME_FIELD = "time"


@dataclass(frozen=True)
class Key:
    t: float
    view: dict[str, Any]  # the full view document at this key (no "time")
    style: dict[str, Any]  # the full style document at this key
    step: int = 0  # the series step at this key


def _quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    out = np.asarray(q, np.float64)
    return out / np.linalg.norm(out)


def _matrix_from_quat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    d = float(a @ b)
    if d < 0:  # the shorter way round
        b, d = -b, -d
    if d > 1 - 1e-9:
        q = a + u * (b - a)
        return q / np.linalg.norm(q)
    theta = math.acos(min(1.0, d))
    return (math.sin((1 - u) * theta) * a + math.sin(u * theta) * b) / math.sin(theta)


def _frame(view: dict[str, Any]) -> tuple[np.ndarray, float]:
    """The camera's rotation (columns right, up, -forward) and its distance to the centre."""
    eye = np.asarray(view["eye"], np.float64)
    center = np.asarray(view["center"], np.float64)
    offset = center - eye
    dist = float(np.linalg.norm(offset))
    forward = offset / dist
    right = np.cross(forward, np.asarray(view["up"], np.float64))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.stack([right, up, -forward], axis=1), dist


def slerp_view(a: dict[str, Any], b: dict[str, Any], u: float) -> dict[str, Any]:
    """The camera fields (eye, center, up) a fraction ``u`` of the way from ``a`` to ``b``."""
    ra, da = _frame(a)
    rb, db = _frame(b)
    rot = _matrix_from_quat(_slerp(_quat_from_matrix(ra), _quat_from_matrix(rb), u))
    center = (1 - u) * np.asarray(a["center"], float) + u * np.asarray(b["center"], float)
    dist = (1 - u) * da + u * db
    eye = center + rot[:, 2] * dist  # -forward points from the centre to the eye
    return {
        "eye": [float(v) for v in eye],
        "center": [float(v) for v in center],
        "up": [float(v) for v in rot[:, 1]],
    }


def lerp(a: Any, b: Any, u: float) -> Any:
    """Numbers linearly (ints rounded), dicts and equal-length lists element-wise,
    anything else held at ``a``."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a
    if isinstance(a, int | float) and isinstance(b, int | float):
        value = (1 - u) * a + u * b
        return round(value) if isinstance(a, int) and isinstance(b, int) else float(value)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [lerp(x, y, u) for x, y in zip(a, b, strict=True)]
    if isinstance(a, dict) and isinstance(b, dict):
        return {k: lerp(v, b[k], u) if k in b else v for k, v in a.items()}
    return a


class Animation:
    """Keys sorted by time; :meth:`at` gives the (view, style) documents at ``t``,
    :meth:`step_at` the series step.

    ``keys_time``: some key's view gives ``time``. ``view_time``: the view
    document has a ``time`` field, so the frames' views carry their step too.
    """

    def __init__(self, keys: list[Key], keys_time: bool = False, view_time: bool = False) -> None:
        self.keys = keys
        self.keys_time = keys_time
        self.view_time = view_time

    @property
    def duration(self) -> float:
        return self.keys[-1].t

    def _segment(self, t: float) -> tuple[Key, Key, float] | Key:
        """The key at or beyond an end, else the two keys around ``t`` and the fraction."""
        keys = self.keys
        if t <= keys[0].t:
            return keys[0]
        if t >= keys[-1].t:
            return keys[-1]
        i = max(j for j in range(len(keys)) if keys[j].t <= t)
        a, b = keys[i], keys[i + 1]
        return a, b, (t - a.t) / (b.t - a.t)

    def at(self, t: float) -> tuple[dict[str, Any], dict[str, Any]]:
        seg = self._segment(t)
        if isinstance(seg, Key):
            return seg.view, seg.style
        a, b, u = seg
        view = lerp({k: v for k, v in a.view.items() if k not in CAMERA_FIELDS}, b.view, u)
        view.update(slerp_view(a.view, b.view, u))
        return view, lerp(a.style, b.style, u)

    def step_at(self, t: float) -> int:
        """The step at ``t``: linear between keys, rounded to the nearest, halves up."""
        seg = self._segment(t)
        if isinstance(seg, Key):
            return seg.step
        a, b, u = seg
        return math.floor((1 - u) * a.step + u * b.step + 0.5 + 1e-9)

    def frame_count(self, fps: float) -> int:
        return int(math.floor(self.duration * fps + 1e-9)) + 1

    def steps(self, fps: float) -> list[int]:
        """The step of every frame (t = 0, 1/fps, ...)."""
        return [self.step_at(i / fps) for i in range(self.frame_count(fps))]

    def frames(self, fps: float) -> Iterator[tuple[View, Style]]:
        """Validated (View, Style) at t = 0, 1/fps, ... up to the last key."""
        for i in range(self.frame_count(fps)):
            view, style = self.at(i / fps)
            if self.view_time:
                view = {**view, TIME_FIELD: self.step_at(i / fps)}
            yield View.from_dict(view), Style.from_dict(style)


def _keys_of(doc: Any, where: str) -> list[Any]:
    if isinstance(doc, dict) and set(doc) == {"keys"}:
        doc = doc["keys"]
    if not isinstance(doc, list) or not doc:
        raise UserError(f"{where}: expected a non-empty list of keys (or {{'keys': [...]}})")
    if len(doc) > MAX_KEYS:
        raise UserError(f"{where}: at most {MAX_KEYS} keys, got {len(doc)}")
    return doc


def step_value(value: Any, at: str) -> int:
    """A key's view ``time``: a step index, integer-valued and >= 0; UserError naming the key."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value < 0
        or value != int(value)
    ):
        raise UserError(
            f"{at}: view '{TIME_FIELD}' must be a step index (an integer >= 0), got {value!r}"
        )
    return int(value)


def time_keys(doc: Any, where: str = "animation") -> dict[int, int]:
    """The step each key's view patch gives (``time``), by key index; checked as
    :func:`parse_animation` checks it (before the base view and style are known)."""
    out: dict[int, int] = {}
    for i, raw in enumerate(_keys_of(doc, where)):
        patch = raw.get("view") if isinstance(raw, dict) else None
        if isinstance(patch, dict) and TIME_FIELD in patch:
            out[i] = step_value(patch[TIME_FIELD], f"{where}: key {i}")
    return out


def parse_animation(
    doc: Any, view: View, style: Style, where: str = "animation", time: int | None = None
) -> Animation:
    """Keys from a document; each key's view/style is validated after patching.

    ``time``: the base step (the first key's unless it gives its own; default
    the base view's ``time``, else 0).
    """
    view_doc, style_doc = view.to_dict(), style.to_dict()
    view_time = TIME_FIELD in view_doc
    base = view_doc.pop(TIME_FIELD, 0)
    step = step_value(base if time is None else time, f"{where}: the base view")
    keys_time = False
    keys: list[Key] = []
    last = -math.inf
    for i, raw in enumerate(_keys_of(doc, where)):
        at = f"{where}: key {i}"
        if not isinstance(raw, dict):
            raise UserError(f"{at} must be an object with 't', 'view', 'style'")
        unknown = set(raw) - {"t", "view", "style"}
        if unknown == {TIME_FIELD}:
            raise UserError(
                f"{at}: unknown field '{TIME_FIELD}' (a key's step goes in its view: "
                f'{{"view": {{"{TIME_FIELD}": T}}}})'
            )
        if unknown:
            raise UserError(f"{at}: unknown field {sorted(unknown)[0]!r}")
        t = raw.get("t")
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
            raise UserError(f"{at}: 't' must be a number of seconds, got {t!r}")
        if not 0 <= t <= MAX_SECONDS or t <= last:
            raise UserError(
                f"{at}: 't' must increase from key to key, within [0, {MAX_SECONDS:g}] s; "
                f"got {t} after {last}"
            )
        last = float(t)
        for field in ("view", "style"):
            if field in raw and not isinstance(raw[field], dict):
                raise UserError(f"{at}: '{field}' must be an object (a patch)")
        patch = dict(raw.get("view", {}))
        if TIME_FIELD in patch:
            step, keys_time = step_value(patch.pop(TIME_FIELD), at), True
        try:
            view_doc = View.from_dict(merge_patch(view_doc, patch)).to_dict()
        except ViewError as exc:
            raise UserError(f"{at}: view: {exc}") from None
        view_doc.pop(TIME_FIELD, None)
        try:
            style_doc = Style.from_dict(merge_patch(style_doc, raw.get("style", {}))).to_dict()
        except StyleError as exc:
            raise UserError(f"{at}: style: {exc}") from None
        keys.append(Key(float(t), view_doc, style_doc, step))
    sizes = {tuple(k.view["size"]) for k in keys}
    if len(sizes) > 1:
        raise UserError(f"{where}: every key must keep one image size, got {sorted(sizes)}")
    return Animation(keys, keys_time, view_time)


def read_animation(path: str | Path) -> tuple[Any, str]:
    """The JSON document of an animation file and the name its errors give it."""
    p = Path(path)
    where = f"animation file {str(p)!r}"
    try:
        return json.loads(p.read_text(encoding="utf-8")), where
    except FileNotFoundError:
        raise UserError(f"{where} not found") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise UserError(f"{where} cannot be read: {exc}") from None


def load_animation(
    path: str | Path, view: View, style: Style, time: int | None = None
) -> Animation:
    doc, where = read_animation(path)
    return parse_animation(doc, view, style, where, time)
