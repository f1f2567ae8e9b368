"""Ready-made styles that adapt to a volume, and the command-line loaders.

The presets follow the paper's Figure 8 sequence: ``plain`` (transfer
function only), ``tone`` (+ tone shading), ``tone-silhouette`` (+ silhouettes),
``depth-cue`` (+ colour depth cueing) and ``illustration`` (two sets: the
dense inner parts tone-shaded with silhouettes, the outer shell more
photorealistic with a view-dependent position fade so the inside shows).
Two more show the later styles together: ``technical`` (a 2-D boundary
table, curvature contours and depth halos) and ``cartoon`` (toon bands with
contours). Their contours are curvature-controlled on a volume prepared with
curvatures and plain n.v silhouettes otherwise, so every preset renders on
every prepared volume.

Thresholds come from the volume's quantised histogram (``meta.index_histogram``
with ``meta.levels`` as values): three-class Otsu separates background,
the outer material (skin, soft tissue, a shell) and the dense parts (bone,
vessels, cores). Opacities are scaled by how much of the volume each class
fills, so a class that fills the box does not fog the image.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cluster.style import contours
from cluster.style.document import Style, StyleError
from cluster.style.thresholds import otsu3
from cluster.style.transfer2d import check_volume
from cluster.style.view import View

SHELL_COLOUR = (0.93, 0.76, 0.62)
DENSE_COLOUR = (1.0, 0.98, 0.92)


@dataclass(frozen=True)
class Classes:
    """Data-unit thresholds and per-class opacities picked from a histogram."""

    t_shell: float  # background | shell
    t_dense: float  # shell | dense
    ramp: float  # half-width of each transition, data units
    a_shell: float  # opacity per dref of the shell class
    a_dense: float  # opacity per dref of the dense class
    top: float  # highest level


def classify(meta: Any) -> Classes:
    """Three-class Otsu over the quantised histogram, with opacity heuristics."""
    levels = np.asarray(meta.levels, dtype=np.float64)
    counts = np.asarray(meta.index_histogram, dtype=np.float64)
    n_long = max(1.0, 1.0 / float(meta.dref))
    try:
        a, b = otsu3(counts, levels)
    except ValueError:  # (nearly) constant volume: split the index range evenly
        a, b = 85, 170
    frac = counts / max(counts.sum(), 1.0)
    f_shell = max(float(frac[a:b].sum()), 1e-6)
    f_dense = max(float(frac[b:].sum()), 1e-6)
    # A ray crosses roughly frac * n voxels of a class; aim for a total optical
    # depth of about 0.8 (shell) and 2 (dense) along an average ray.
    a_shell = float(np.clip(0.8 / (f_shell * n_long), 0.005, 0.08))
    a_dense = float(np.clip(2.0 / (f_dense * n_long), 0.05, 0.6))
    t_shell = 0.5 * (levels[a - 1] + levels[a])
    t_dense = 0.5 * (levels[b - 1] + levels[b])
    ramp = max(0.08 * (t_dense - t_shell), 1e-9 * max(1.0, abs(t_dense)))
    return Classes(t_shell, t_dense, ramp, a_shell, a_dense, float(levels[-1]))


def _tf_both(c: Classes) -> list[list[float]]:
    r, s, d = c.ramp, SHELL_COLOUR, DENSE_COLOUR
    top = max(c.top, c.t_dense + 2 * r)
    return [
        [c.t_shell - r, *s, 0.0],
        [c.t_shell + r, *s, c.a_shell],
        [c.t_dense - r, *s, c.a_shell],
        [c.t_dense + r, *d, c.a_dense],
        [top, *d, c.a_dense],
    ]


def _tf_shell(c: Classes) -> list[list[float]]:
    r, s = c.ramp, SHELL_COLOUR
    return [
        [c.t_shell - r, *s, 0.0],
        [c.t_shell + r, *s, c.a_shell],
        [c.t_dense - r, *s, c.a_shell],
        [c.t_dense + r, *s, 0.0],
    ]


def _tf_dense(c: Classes) -> list[list[float]]:
    r, d = c.ramp, DENSE_COLOUR
    top = max(c.top, c.t_dense + 2 * r)
    return [[c.t_dense - r, *d, 0.0], [c.t_dense + r, *d, c.a_dense], [top, *d, c.a_dense]]


_OFF = {"enabled": False}
_SIL = {"enabled": True, "width": 0.25, "fade": 0.2, "opacity": 1.0, "color": [0, 0, 0]}


def _one_set(c: Classes, tone: bool, sil: bool, depth: bool, name: str) -> dict[str, Any]:
    return {
        "depth_cue": {"enabled": depth},
        "sets": [
            {
                "name": name,
                "transfer": {"space": "value", "points": _tf_both(c)},
                "tone": {"enabled": tone},
                "silhouette": _SIL if sil else _OFF,
                "specular": _OFF,
                "gradient": {"enabled": sil, "tone": [[0, 1], [1, 1]]},
                "position": _OFF,
            }
        ],
    }


def _illustration(c: Classes) -> dict[str, Any]:
    inner = {
        "name": "inner",
        "transfer": {"space": "value", "points": _tf_dense(c)},
        "tone": {"enabled": True},
        "silhouette": _SIL,
        "specular": _OFF,
        "gradient": {"enabled": True, "tone": [[0, 1], [1, 1]]},
        "position": _OFF,
    }
    shell = {
        "name": "shell",
        "transfer": {"space": "value", "points": _tf_shell(c)},
        # Grey, Lambert-like keys and a highlight: the "photorealistic" look.
        "tone": {"enabled": True, "keys": [[-1, 0.2, 0.2, 0.2], [0, 0.3, 0.3, 0.3], [1, 1, 1, 1]]},
        "silhouette": _OFF,
        "specular": {"enabled": True, "strength": 0.35, "shininess": 32},
        "gradient": {"enabled": True, "tone": [[0, 0.3], [0.1, 1], [1, 1]]},
        # Nearest material (u = 0) nearly transparent, so the inside shows.
        "position": {
            "enabled": True,
            "space": "view",
            "axis": [0, 0, -1],
            "points": [[0, 1, 1, 1, 0.08], [0.45, 1, 1, 1, 0.25], [0.75, 1, 1, 1, 1]],
        },
    }
    return {"depth_cue": {"enabled": True}, "sets": [inner, shell]}


def _boundary_gradient(meta: Any, lo: int) -> float:
    """A normalised gradient magnitude that separates boundaries from interiors among the
    texels of scalar index ``lo`` and above: three times their median magnitude (the 2-D
    histogram's; 0.1 without one), kept in [0.02, 0.5]."""
    joint = getattr(meta, "histogram2d", None)
    if joint is None:
        return 0.1
    counts = np.asarray(joint, dtype=np.float64)[lo:].sum(axis=0)
    if counts.sum() <= 0:
        return 0.1
    median = float(np.searchsorted(np.cumsum(counts), 0.5 * counts.sum())) / 255.0
    return float(np.clip(3.0 * median, 0.02, 0.5))


def _contour(meta: Any, pixels: float) -> dict[str, Any]:
    """A black line ``pixels`` wide where the volume has curvatures, else the plain one."""
    if getattr(meta, "curvature", False):
        return {**_SIL, "thickness": pixels, "fade": 0.5}
    return _SIL


def _technical(c: Classes, meta: Any) -> dict[str, Any]:
    levels = np.asarray(meta.levels, dtype=np.float64)
    lo_v, hi_v = float(levels[0]), float(levels[-1])
    a = int(np.searchsorted(levels, c.t_shell))
    g = _boundary_gradient(meta, min(a, 255))

    def rect(
        v0: float, v1: float, g0: float, colour: tuple[float, ...], opacity: float
    ) -> dict[str, Any]:
        v0, v1 = max(v0, lo_v), min(v1, hi_v)
        if v1 <= v0:  # (nearly) constant volume: the whole value range
            v0, v1 = lo_v, max(hi_v, lo_v + 1.0)
        return {
            "shape": "rectangle",
            "value": [v0, v1],
            "gradient": [g0, 1.0],
            "color": list(colour),
            "opacity": opacity,
        }

    top = max(c.top, c.t_dense + 2 * c.ramp)
    boundary = {
        "name": "boundaries",
        "transfer": {
            "space": "value",
            "primitives": [
                # The shell's boundaries faint and bluish, the dense parts' opaque.
                rect(c.t_shell - c.ramp, c.t_dense - c.ramp, g, (0.72, 0.8, 0.92), c.a_shell),
                rect(c.t_dense - c.ramp, top, 0.5 * g, DENSE_COLOUR, c.a_dense),
            ],
        },
        "tone": {"enabled": True},
        "silhouette": _contour(meta, 1.5),
        "specular": _OFF,
        "gradient": {"enabled": False},
        "position": _OFF,
    }
    halo = {"enabled": True, "width": 6, "strength": 0.6}
    return {"depth_cue": {"enabled": False}, "halo": halo, "sets": [boundary]}


def _cartoon(c: Classes, meta: Any) -> dict[str, Any]:
    warm = [[-1, 0.45, 0.35, 0.55], [0, 0.8, 0.6, 0.5], [1, 1.0, 0.95, 0.8]]
    return {
        "depth_cue": {"enabled": False},
        "sets": [
            {
                "name": "cartoon",
                "transfer": {"space": "value", "points": _tf_both(c)},
                "tone": {"enabled": True, "keys": warm, "bands": 3, "band_smooth": 0.1},
                "silhouette": _contour(meta, 2.0),
                "specular": _OFF,
                "gradient": {"enabled": True, "tone": [[0, 1], [1, 1]]},
                "position": _OFF,
            }
        ],
    }


_PRESETS: dict[str, Callable[[Classes], dict[str, Any]]] = {
    "plain": lambda c: _one_set(c, False, False, False, "plain"),
    "tone": lambda c: _one_set(c, True, False, False, "tone"),
    "tone-silhouette": lambda c: _one_set(c, True, True, False, "tone-silhouette"),
    "depth-cue": lambda c: _one_set(c, True, True, True, "depth-cue"),
    "illustration": _illustration,
}
#: The presets of the later styles, which also read the volume's meta.
_META_PRESETS: dict[str, Callable[[Classes, Any], dict[str, Any]]] = {
    "technical": _technical,
    "cartoon": _cartoon,
}


def figure8() -> list[str]:
    """The presets of the paper's Figure 8 sequence, in its order."""
    return list(_PRESETS)


def names() -> list[str]:
    """Preset names: the Figure 8 order, then the later styles."""
    return [*_PRESETS, *_META_PRESETS]


def _check_name(name: str) -> None:
    if name not in _PRESETS and name not in _META_PRESETS:
        raise StyleError(f"unknown preset {name!r} (choose from: {', '.join(names())})")


def document(name: str, meta: Any) -> dict[str, Any]:
    """The preset as a plain style dict (before validation)."""
    _check_name(name)
    if name in _META_PRESETS:
        return _META_PRESETS[name](classify(meta), meta)
    return _PRESETS[name](classify(meta))


def get(name: str, meta: Any) -> Style:
    """The named preset, its thresholds picked from ``meta``'s histogram."""
    return Style.from_dict(document(name, meta))


def load_style(arg: str | Path | None, meta: Any) -> Style:
    """A style from the command line: ``None`` (defaults), ``preset:NAME`` or a JSON path."""
    if arg is None:
        return Style()
    text = str(arg)
    if text.startswith("preset:"):
        return get(text[len("preset:") :], meta)
    style = Style.from_json(text)
    check_fits_volume(style, meta)
    return style


def check_fits_volume(style: Style, meta: Any) -> None:
    """StyleError naming the field where ``style`` asks what ``meta``'s volume lacks: a 2-D
    primitive outside its range, or contours on a volume prepared without curvatures."""
    check_volume(style, meta)
    contours.check_volume(style, meta)


def check_style_arg(arg: str | Path | None) -> None:
    """Reject a bad ``--style`` before any expensive work (a preset needs no volume to name)."""
    if arg is None:
        return
    text = str(arg)
    if text.startswith("preset:"):
        _check_name(text[len("preset:") :])
    else:
        Style.from_json(text)


def load_view(arg: str | Path | None) -> View:
    """A view from the command line: ``None`` (defaults) or a JSON path."""
    if arg is None:
        return View()
    return View.from_json(arg)
