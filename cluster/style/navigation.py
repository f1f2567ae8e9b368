"""Pointer navigation over a view document: the web page's camera maths in Python.

The browser page does this in ``cluster/web/static/js/camera.js``; this module
is its Python twin for Python front ends (the notebook widget). The two are
kept equal by tests/test_style_navigation.py, which runs camera.js under node
on the same inputs. Conventions (both): drag = trackball rotation about
``center`` (half a turn across the image height), shift-drag = pan (the scene
follows the pointer), wheel = zoom (``exp(0.0015 * deltaY)``, positive = out).
Distances are in image pixels; every function returns a new document.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

Vec = np.ndarray


def _round(v: float, digits: int) -> float:
    """JavaScript's ``Math.round(v * 10^d) / 10^d`` (halves round up, not to even)."""
    f = 10.0**digits
    return math.floor(v * f + 0.5) / f


def _r6(v: Vec) -> list[float]:
    return [_round(float(x), 6) for x in v]


def _unit(v: Vec) -> Vec:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _clamp(v: float, lo: float, hi: float) -> float:
    return min(hi, max(lo, v))


def _rotate(v: Vec, k: Vec, angle: float) -> Vec:
    """Rodrigues' rotation of ``v`` about the unit axis ``k``."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(k, v) * s + k * (float(k @ v) * (1 - c))


def _vec(view: dict[str, Any], key: str, default: list[float]) -> Vec:
    return np.asarray(view.get(key, default), np.float64)


def basis(view: dict[str, Any]) -> tuple[Vec, Vec, Vec]:
    """Orthonormal (forward, right, up) of a view document."""
    eye, center = _vec(view, "eye", [0, 0, 3]), _vec(view, "center", [0, 0, 0])
    forward = _unit(center - eye)
    right = np.cross(forward, _vec(view, "up", [0, 1, 0]))
    if np.linalg.norm(right) < 1e-9:
        right = np.cross(forward, np.array([1.0, 0.0, 0.0]))
    right = _unit(right)
    return forward, right, np.cross(right, forward)


def orbit(view: dict[str, Any], dx: float, dy: float, size: float) -> dict[str, Any]:
    """Trackball: a drag of ``(dx, dy)`` pixels on an image ``size`` pixels tall."""
    _, right, up = basis(view)
    speed = math.pi / max(1.0, size)
    # Rotating the scene right = moving the eye left around the centre.
    axis = _unit(up * -dx + right * -dy)
    angle = math.hypot(dx, dy) * speed
    out = copy.deepcopy(view)
    if not angle > 0:
        return out
    center = _vec(view, "center", [0, 0, 0])
    offset = _rotate(_vec(view, "eye", [0, 0, 3]) - center, axis, angle)
    out["eye"] = _r6(center + offset)
    out["up"] = _r6(_unit(_rotate(up, axis, angle)))
    return out


def _visible_height(view: dict[str, Any]) -> float:
    if view.get("projection") == "perspective":
        dist = float(np.linalg.norm(_vec(view, "eye", [0, 0, 3]) - _vec(view, "center", [0, 0, 0])))
        return 2 * dist * math.tan((view.get("fov_y") or 30) * math.pi / 360)
    return float(view.get("ortho_height") or 1.2)


def pan(view: dict[str, Any], dx: float, dy: float, size: float) -> dict[str, Any]:
    """Pan by ``(dx, dy)`` pixels on an image ``size`` pixels tall: the scene follows."""
    _, right, up = basis(view)
    per_pixel = _visible_height(view) / max(1.0, size)
    move = right * (-dx * per_pixel) + up * (dy * per_pixel)
    out = copy.deepcopy(view)
    out["eye"] = _r6(_vec(view, "eye", [0, 0, 3]) + move)
    out["center"] = _r6(_vec(view, "center", [0, 0, 0]) + move)
    return out


def zoom(view: dict[str, Any], delta_y: float) -> dict[str, Any]:
    """Zoom by a wheel delta (positive = out): perspective moves the eye, else ortho_height."""
    factor = math.exp(_clamp(delta_y, -500, 500) * 0.0015)
    out = copy.deepcopy(view)
    if view.get("projection") == "perspective":
        center = _vec(view, "center", [0, 0, 0])
        offset = _vec(view, "eye", [0, 0, 3]) - center
        dist = _clamp(float(np.linalg.norm(offset)) * factor, 0.6, 50)
        out["eye"] = _r6(center + _unit(offset) * dist)
    else:
        out["ortho_height"] = _round(
            _clamp((view.get("ortho_height") or 1.2) * factor, 0.05, 20), 6
        )
    return out
