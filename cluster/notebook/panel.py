"""A small ipywidgets panel for a :class:`~cluster.notebook.Viewer`: a preset, the
first rendering set's silhouette width, tone keys, toon bands and lit sphere, depth cueing,
depth halos, the classification (docs/contract.md#classification) and curvature contours;
below them, for a time series, the time bar (:mod:`cluster.notebook.timebar`)."""

from __future__ import annotations

from typing import Any

from cluster.notebook.timebar import TimeBar
from cluster.style import presets
from cluster.style.document import (
    CLASSIFICATIONS,
    DEFAULT_CLASSIFICATION,
    MAX_BANDS,
    MIN_BANDS,
)
from cluster.style.halo import MAX_WIDTH
from cluster.style.spheres import BUILTINS

NO_SPHERE = "(off)"


def _hex(rgb: list[float]) -> str:
    return "#" + "".join(f"{round(max(0.0, min(1.0, c)) * 255):02x}" for c in rgb[:3])


def _rgb(text: str) -> list[float]:
    text = text.lstrip("#")
    return [int(text[i : i + 2], 16) / 255 for i in (0, 2, 4)]


def make_panel(viewer: Any) -> Any:
    """``HBox(viewer, controls)``; each control patches the shared style on release."""
    import ipywidgets as w

    style = viewer.style
    first = style["sets"][0]
    keys = first["tone"]["keys"]
    preset = w.Dropdown(options=["(current)", *presets.names()], description="preset")
    width = w.FloatSlider(
        value=first["silhouette"]["width"],
        min=0.0,
        max=1.0,
        step=0.01,
        description="silhouette",
        continuous_update=False,
    )
    cool = w.ColorPicker(value=_hex(keys[0][1:]), description="tone cool")
    warm = w.ColorPicker(value=_hex(keys[-1][1:]), description="tone warm")
    bands = w.IntSlider(
        value=first["tone"].get("bands") or 0,
        min=0,
        max=MAX_BANDS,
        description="bands (0 off)",
        continuous_update=False,
    )
    lit = first.get("lit_sphere") or {}
    own = [] if lit.get("image", "clay") in BUILTINS else [lit["image"]]
    sphere = w.Dropdown(
        options=[NO_SPHERE, *BUILTINS, *own],
        value=lit["image"] if lit.get("enabled") else NO_SPHERE,
        description="lit sphere",
    )
    depth = w.Checkbox(value=bool(style["depth_cue"]["enabled"]), description="depth cue")
    halo_doc = style.get("halo") or {}
    halo = w.IntSlider(
        value=halo_doc.get("width", 0) if halo_doc.get("enabled") else 0,
        min=0,
        max=MAX_WIDTH,
        description="halo (0 off)",
        continuous_update=False,
    )
    contour = w.FloatSlider(
        value=first["silhouette"].get("thickness") or 0.0,
        min=0.0,
        max=16.0,
        step=0.5,
        description="contour px",
        continuous_update=False,
    )
    classification = w.Dropdown(
        options=list(CLASSIFICATIONS),
        value=style.get("classification", DEFAULT_CLASSIFICATION),
        description="classify",
    )

    def on_preset(change: dict) -> None:
        if change["new"] != "(current)":
            viewer.style = f"preset:{change['new']}"

    def on_width(change: dict) -> None:
        viewer.patch_set(0, {"silhouette": {"enabled": True, "width": change["new"]}})

    def on_tone(_: dict) -> None:
        tone = [[-1.0, *_rgb(cool.value)], [1.0, *_rgb(warm.value)]]
        viewer.patch_set(0, {"tone": {"enabled": True, "keys": tone}})

    def on_bands(change: dict) -> None:
        k = int(change["new"])
        viewer.patch_set(0, {"tone": {"enabled": True, "bands": k if k >= MIN_BANDS else 0}})

    def on_sphere(change: dict) -> None:
        on = change["new"] != NO_SPHERE
        patch = {"enabled": on, **({"image": change["new"]} if on else {})}
        viewer.patch_set(0, {"lit_sphere": patch})

    def on_depth(change: dict) -> None:
        viewer.style = {"depth_cue": {"enabled": bool(change["new"])}}

    def on_halo(change: dict) -> None:  # the band's width in pixels; 0: off
        width = int(change["new"])
        viewer.style = {"halo": {"enabled": True, "width": width} if width else {"enabled": False}}

    def on_contour(change: dict) -> None:  # curvature contours, pixels wide; 0: off
        t = float(change["new"])
        viewer.patch_set(0, {"silhouette": {"enabled": True, "thickness": t if t > 0 else None}})

    def on_classification(change: dict) -> None:
        viewer.style = {"classification": change["new"]}

    preset.observe(on_preset, names="value")
    width.observe(on_width, names="value")
    cool.observe(on_tone, names="value")
    warm.observe(on_tone, names="value")
    bands.observe(on_bands, names="value")
    sphere.observe(on_sphere, names="value")
    depth.observe(on_depth, names="value")
    classification.observe(on_classification, names="value")
    halo.observe(on_halo, names="value")
    contour.observe(on_contour, names="value")
    controls = [preset, width, cool, warm, depth, classification, bands, sphere, halo, contour]
    if viewer.steps > 1:
        controls.append(TimeBar(viewer).box)
    return w.HBox([viewer, w.VBox(controls)])
