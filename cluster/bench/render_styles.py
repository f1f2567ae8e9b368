"""The style features' cost: each frame with one feature on, beside the same frame without it.

Part of the ``render`` suite (docs/style.md; the bars are the style issue's):
one 256^3 brick, 512^2, the CPU backend, the one-set style of
:mod:`cluster.bench.render` (``base``) against ``base`` with one feature
turned on, the two taking turns view by view so load from elsewhere falls on
both alike. Each feature is one entry of :data:`FEATURES`: a function from
the base style document (a dict, never changed in place) and the volume's
meta to the document with the feature on, and its bar (the ratio of median
frame times it must stay below).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cluster.style import Style


@dataclass(frozen=True)
class Feature:
    """A style feature's switch and its bar (with-feature / without, medians)."""

    label: str
    turn_on: Callable[[dict[str, Any], Any], dict[str, Any]]
    bar: float


def _toon_bands(doc: dict[str, Any], meta: Any) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    for s in out["sets"]:
        s.setdefault("tone", {}).update(bands=4, band_smooth=0.2)
    return out


def _transfer_2d(doc: dict[str, Any], meta: Any) -> dict[str, Any]:
    """A rectangle pair over the base TF's visible values: the boundary (high gradient
    magnitude) opaque and warm, the material inside it (low) fainter."""
    out = copy.deepcopy(doc)
    levels = meta.levels
    for s in out["sets"]:
        tr = s.get("transfer", {})
        pts = tr.get("points", [])
        shown = [p[0] for p in pts if p[4] > 0]
        lo = max(min(shown), float(levels[0])) if shown else float(levels[0])
        a = max((p[4] for p in pts), default=0.5)
        span = [lo, float(levels[-1])]
        s["transfer"] = {
            "space": "value",
            "primitives": [
                {"shape": "rectangle", "value": span, "gradient": [0, 0.3],
                 "color": [0.5, 0.6, 0.9], "opacity": 0.3 * a},
                {"shape": "rectangle", "value": span, "gradient": [0.3, 1],
                 "color": [1, 0.85, 0.7], "opacity": a},
            ],
        }  # fmt: skip
    return out


def _lit_sphere(doc: dict[str, Any], meta: Any) -> dict[str, Any]:
    """Every set shaded by the built-in "metal" sphere instead of its tone and highlight."""
    out = copy.deepcopy(doc)
    for s in out["sets"]:
        s["lit_sphere"] = {"enabled": True, "image": "metal"}
    return out


def _contours(doc: dict[str, Any], meta: Any) -> dict[str, Any]:
    """Every set's silhouette as curvature contours 2 pixels wide (the base's own fade)."""
    out = copy.deepcopy(doc)
    for s in out["sets"]:
        s.setdefault("silhouette", {}).update(enabled=True, thickness=2.0)
    return out


#: Every feature timed against the base frame, in the order the report lists them.
FEATURES: dict[str, Feature] = {
    "toon_bands": Feature("toon bands (4, smoothed 0.2)", _toon_bands, 1.05),
    "transfer_2d": Feature("2-D transfer function (2 rectangles)", _transfer_2d, 1.15),
    "lit_sphere": Feature("lit sphere (built-in metal)", _lit_sphere, 1.1),
    "contours": Feature("curvature contours (2 pixels)", _contours, 1.5),
}


def styles(base: dict[str, Any], meta: Any, classification: str) -> dict[str, Style]:
    """``base`` and each feature's document as styles, all of one classification."""
    out = {"base": Style.from_dict(dict(base, classification=classification))}
    for key, feature in FEATURES.items():
        doc = feature.turn_on(base, meta)
        out[key] = Style.from_dict(dict(doc, classification=classification))
    return out


def ratios(timed: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each feature's median frame time over the base's, with its bar and verdict."""
    base = timed["base"]["median_s"]
    out = {}
    for key, feature in FEATURES.items():
        if key not in timed:
            continue
        ratio = timed[key]["median_s"] / base
        out[key] = {
            "label": feature.label,
            "median_s": timed[key]["median_s"],
            "base_median_s": base,
            "ratio": ratio,
            "bar": feature.bar,
            "passed": ratio <= feature.bar,
        }
    return out
