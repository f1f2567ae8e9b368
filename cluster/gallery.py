"""``python -m cluster.gallery docs/gallery`` (``make gallery``): example images.

Renders every preset on the built-in phantom and on each real volume found in
``../shared/data`` (missing ones are skipped), as PNGs ``<volume>_<preset>.png``,
plus ``figure8_<volume>.png``: a labelled montage of the Figure 8 sequence of
Lum & Ma on a real CT, for the README; ``presets_later.png``: the later styles'
presets on three volumes; ``forehead_vhf_head_ct.png``: the VHF head's forehead
in the ``tone`` still with each classification (docs/performance.md#classification).

It also renders the feature strips for docs/style.md, ``feature_<group>.png``:
per group of style fields (and the view's ``clip``), 2-4 labelled panels of
the built-in phantom, each the same base style with one field changed
(``--features``: only these).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from cluster.errors import UserError
from cluster.gallery_contours import contour_panels
from cluster.gallery_montage import save_row
from cluster.node import create_context
from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import to_rgb8
from cluster.style import Style, View, merge_patch, presets
from cluster.style.document import CLASSIFICATIONS, DEFAULT_CLASSIFICATION
from cluster.style.spheres import BUILTINS
from cluster.volume import load, resolve
from cluster.volume.prepare import MAX_BRICK, MIN_BRICK

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SIZE = 512
# Eye per volume (world space): CTs are stored with z along the body axis.
VOLUMES: dict[str, tuple[str, dict[str, Any]]] = {
    "phantom": ("builtin:phantom@96", {"eye": [1.2, 1.4, 2.4]}),
    "vhf_head_ct": ("vhf_head_ct.h5", {"eye": [0.0, -3.0, 0.4], "up": [0, 0, 1]}),
    "bunny_ct": ("bunny_ct.h5", {"eye": [2.4, -0.8, 1.6], "up": [0, 0, 1]}),
    "headsq_quarter_ct": ("headsq_quarter_ct.h5", {"eye": [0.0, -3.0, 0.4], "up": [0, 0, 1]}),
    "carotid_mra": ("carotid_mra.h5", {"eye": [0.6, -2.6, 1.2], "up": [0, 0, 1]}),
    "neghip_sim": ("neghip_sim.h5", {"eye": [1.6, 1.2, 2.2]}),
}
FIGURE8 = ("vhf_head_ct", "bunny_ct", "headsq_quarter_ct")
LATER_PRESETS_ON = ("phantom", "bunny_ct", "carotid_mra")  # (presets_later.png)
#: The forehead figure: volume, preset, crop (rows, columns as fractions of the frame), zoom.
FOREHEAD = ("vhf_head_ct", "tone", (0.18, 0.48), (0.32, 0.68), 3)


def aligned_brick(source: str) -> int:
    """The one-worker brick size whose texels sit on the input's voxel centres.

    A brick of B texels spans its voxels with one ghost texel each side, so
    B = voxels + 2 along the longest axis makes resampling the identity there
    (the ``quality`` bench suite found resampling the largest error source of
    a 128^3 or 256^3 brick: docs/performance.md, "Image quality").
    """
    shape = load(source, lazy=True).data.shape
    return int(min(MAX_BRICK, max(MIN_BRICK, max(shape) + 2)))


def render_volume(name: str, source: str, view_patch: dict, out: Path, ctx) -> list:
    path = resolve(source, 1, aligned_brick(source), progress=False)
    view = View.from_dict({"size": [SIZE, SIZE], **view_patch})
    images = []
    with OfflineRenderer(path, ctx) as offline:
        for preset in presets.names():
            image, pal = offline.render(presets.get(preset, offline.meta), view)
            rgb = to_rgb8(image, pal.background)
            Image.fromarray(rgb).save(out / f"{name}_{preset}.png", optimize=True)
            images.append((preset, rgb))
        if name == FOREHEAD[0]:
            _forehead(offline, view, out)
    return images


def render_forehead(
    source: str, view_patch: dict, out: Path, ctx: Any = None, brick: int = 0, size: int = SIZE
) -> list[tuple[str, np.ndarray]]:
    """``out/forehead_vhf_head_ct.png`` (:data:`FOREHEAD`): the crop of each classification's still.

    The product's still (the preset's passes, jittered, as ``npr-cluster
    render`` writes it) on the gallery's brick (``brick`` 0: the aligned one),
    cropped, enlarged by nearest neighbour and labelled. Returns the labels and
    the unenlarged 8-bit crops.
    """
    path = resolve(source, 1, brick or aligned_brick(source), progress=False)
    view = View.from_dict({"size": [size, size], **view_patch})
    with OfflineRenderer(path, ctx) as offline:
        return _forehead(offline, view, out)


def _forehead(offline: OfflineRenderer, view: View, out: Path) -> list[tuple[str, np.ndarray]]:
    """:func:`render_forehead` with the volume's renderer open and the view made."""
    name, preset, (r0, r1), (c0, c1), zoom = FOREHEAD
    w, h = view.size[0], view.size[1]
    rows = slice(round(r0 * h), round(r1 * h))
    cols = slice(round(c0 * w), round(c1 * w))
    crops = []
    style = presets.get(preset, offline.meta)
    for mode in CLASSIFICATIONS:
        image, pal = offline.render(dataclasses.replace(style, classification=mode), view)
        label = f"{mode} (default)" if mode == DEFAULT_CLASSIFICATION else mode
        crops.append((label, to_rgb8(image, pal.background)[rows, cols]))
    tiles = [
        _labelled(np.repeat(np.repeat(crop, zoom, 0), zoom, 1), f"{label}, {preset}, {zoom}x")
        for label, crop in crops
    ]
    gap = np.full((tiles[0].shape[0], 6, 3), 255, np.uint8)
    row = np.concatenate([tiles[0], *(t for tile in tiles[1:] for t in (gap, tile))], axis=1)
    Image.fromarray(row).save(out / f"forehead_{name}.png", optimize=True)
    return crops


# --- Feature strips: one style field varied per strip, for docs/style.md ------

FEATURE_SOURCE = "builtin:phantom@128"
FEATURE_BRICK = 128
FEATURE_SIZE = 160
FEATURE_VIEW = {"eye": [1.2, 1.4, 2.4], "ortho_height": 1.0}
LABEL_BAND = 16
#: The halo strip's coloured band.
BLUE = [0.1, 0.15, 0.45]
#: A close-up of the ellipsoid's upper left rim (the classification strip).
CLOSE_UP = {"ortho_height": 0.3, "center": [-0.12, 0.14, 0.05]}

Panel = tuple[str, dict] | tuple[str, dict, dict]
"""``(label, style document)``, or with a view patch for the view-field strips."""


def _patched(base: dict, top: dict | None = None, **set0: Any) -> dict:
    """``base`` with a merge patch on the document and one on its first set."""
    doc = merge_patch(copy.deepcopy(base), top or {})
    if set0:
        doc["sets"] = [merge_patch(doc["sets"][0], set0), *doc["sets"][1:]]
    return doc


def _scaled_tf(points: list[list[float]], factor: float) -> list[list[float]]:
    return [[v, r, g, b, min(1.0, a * factor)] for v, r, g, b, a in points]


def _transfer_2d_panels(base: dict, c: Any, meta: Any) -> list[Panel]:
    """The 2-D TF strip: over the dense parts' values, a rectangle at low gradient
    magnitude (the inside of each part), one at high (its boundaries), both."""
    span = [c.t_dense - c.ramp, float(meta.levels[-1])]
    low = {"shape": "rectangle", "value": span, "gradient": [0, 0.1], "color": [0.45, 0.55, 0.9]}
    high = {**low, "gradient": [0.2, 1], "color": [1, 0.8, 0.55], "opacity": c.a_dense}

    def two_d(*prims: dict) -> dict:
        return _patched(base, transfer={"space": "value", "primitives": list(prims)})

    return [
        ("1-D: dense parts", base),
        ("2-D: low |grad|", two_d({**low, "opacity": c.a_dense})),
        ("2-D: high |grad|", two_d(high)),
        ("2-D: both, low faint", two_d({**low, "opacity": 0.3 * c.a_dense}, high)),
    ]


def feature_panels(meta: Any) -> dict[str, list[Panel]]:
    """Per field group, the labelled style documents of its strip.

    Within a strip every panel is one base document with one field changed,
    and the label names the value shown (the ``clip`` strip changes a view
    field instead: its panels carry a view patch). The usual base is the
    ``tone-silhouette`` preset for this volume with the depth cue off and a
    transfer function that shows only the dense parts (so the outer shell
    hides nothing); the opacity and position strips keep the preset's shell,
    the specular strip darkens the tone keys so highlights show, and the sets
    strip takes the ``illustration`` preset apart.
    """
    c = presets.classify(meta)
    d = presets.DENSE_COLOUR
    top = max(c.top, c.t_dense + 2 * c.ramp)

    def window(lo: float, ramp: float) -> dict:
        """Opaque-ish dense colour from ``lo`` (ramping over ``2 ramp``) to the top."""
        pts = [[lo - ramp, *d, 0.0], [lo + ramp, *d, c.a_dense], [top + 1.0, *d, c.a_dense]]
        return {"space": "value", "points": pts}

    # Base: the tone-silhouette preset with only the dense parts visible, so
    # the NPR terms are not hidden behind the outer shell.
    preset = presets.document("tone-silhouette", meta)
    both = preset["sets"][0]["transfer"]["points"]
    base = _patched(preset, {"depth_cue": {"enabled": False}}, transfer=window(c.t_dense, c.ramp))
    sil = base["sets"][0]["silhouette"]
    cool, warm = [0.25, 0.3, 0.6], [1.0, 0.85, 0.5]
    narrow = c.t_dense + 0.7 * (top - c.t_dense)
    # A window closed on both sides: one value band (the phantom's block) and
    # the thin iso-shells where other boundaries pass through it.
    band = c.t_dense + 0.1 * (top - c.t_dense)
    pts = [[band - 2 * c.ramp, *d, 0.0], [band - c.ramp, *d, c.a_dense]]
    pts += [[band + c.ramp, *d, c.a_dense], [band + 2 * c.ramp, *d, 0.0]]
    bounded = {"space": "value", "points": pts}
    # Darker tone keys for the specular strip, so white highlights stand out.
    dark = _patched(base, tone={"keys": [[-1, 0.12, 0.14, 0.3], [1, 0.55, 0.45, 0.28]]})
    # A wide grey ramp lit from the upper right for the toon-bands strip, so
    # the visible normals span most bands and the levels stand apart.
    grey = _patched(
        base, {"light": [1, 1, 0.4]}, tone={"keys": [[-1, 0.05, 0.05, 0.05], [1, 1, 1, 1]]}
    )

    def spec(strength: float, shininess: float) -> dict:
        return {"enabled": True, "strength": strength, "shininess": shininess}

    def fade(space: str, axis: list[float]) -> dict:
        """Opacity x0.05 over the first 45 % along ``axis``, full from 70 %."""
        pts = [[0, 1, 1, 1, 0.05], [0.45, 1, 1, 1, 0.05], [0.7, 1, 1, 1, 1], [1, 1, 1, 1, 1]]
        return {"enabled": True, "space": space, "axis": axis, "points": pts}

    strong_cue = {"enabled": True, "near": [1, 1, 1], "far": [0.2, 0.3, 0.9]}
    edges = [[0, 0.05], [0.3, 1], [1, 1]]
    sharp = [[0, 0], [0.5, 0], [0.7, 1], [1, 1]]
    illus = presets.document("illustration", meta)
    inner, shell = illus["sets"]
    return {
        "transfer-opacity": [
            (f"shell + dense, a x{k:g}", _patched(preset, transfer={"points": _scaled_tf(both, k)}))
            for k in (0.25, 1.0, 4.0)
        ],
        "transfer-window": [
            (f"from {narrow:.0f}: vessels", _patched(base, transfer=window(narrow, c.ramp))),
            (f"from {c.t_dense:.0f}: dense", base),
            (f"from {c.t_shell:.0f}: + shell", preset),
            (f"band {band - c.ramp:.0f}..{band + c.ramp:.0f}", _patched(base, transfer=bounded)),
        ],
        "transfer-2d": _transfer_2d_panels(base, c, meta),
        "tone": [
            ("tone off", _patched(base, tone={"enabled": False})),
            ("smooth (default keys)", base),
            (
                "cel (step at N.L = 0.2)",
                _patched(
                    base, tone={"keys": [[-1, *cool], [0.2, *cool], [0.2, *warm], [1, *warm]]}
                ),
            ),
            (
                "three bands, grey",
                _patched(
                    base,
                    tone={
                        "keys": [
                            [-1, 0.3, 0.3, 0.3],
                            [-0.2, 0.3, 0.3, 0.3],
                            [-0.2, 0.65, 0.65, 0.65],
                            [0.5, 0.65, 0.65, 0.65],
                            [0.5, 1, 1, 1],
                            [1, 1, 1, 1],
                        ]
                    },
                ),
            ),
        ],
        "tone-bands": [
            ("bands off (grey keys)", grey),
            *(
                (
                    f"{k} bands{', smooth 0.5' if sm else ''}",
                    _patched(grey, tone={"bands": k, "band_smooth": sm}),
                )
                for k, sm in ((3, 0.0), (6, 0.0), (3, 0.5))
            ),
        ],
        "halo": [
            ("halo off", base),
            *(
                (label, _patched(base, {"halo": {"enabled": True, **halo}}))
                for label, halo in (
                    ("width 3", {"width": 3}),
                    ("width 8", {"width": 8}),
                    ("width 8, strength 1, blue", {"width": 8, "strength": 1.0, "color": BLUE}),
                )
            ),
        ],
        "contours": contour_panels(base),  # (cluster.gallery_contours)
        "lit-sphere": [
            (f"lit sphere {name}", _patched(base, lit_sphere={"enabled": True, "image": name}))
            for name in BUILTINS
        ],
        "silhouette-width": [
            ("silhouette off", _patched(base, silhouette={"enabled": False})),
            *(
                (f"width {w:g}", _patched(base, silhouette={**sil, "width": w, "fade": 0.1}))
                for w in (0.1, 0.3, 0.6)
            ),
        ],
        "silhouette-look": [
            ("opacity 0.3", _patched(base, silhouette={"opacity": 0.3})),
            ("opacity 1", base),
            ("color [0.8, 0.1, 0.1]", _patched(base, silhouette={"color": [0.8, 0.1, 0.1]})),
            ("fade 0 (hard edge)", _patched(base, silhouette={"fade": 0.0})),
        ],
        "specular": [
            ("specular off", dark),
            ("strength 0.5, shininess 8", _patched(dark, specular=spec(0.5, 8))),
            ("strength 0.5, shininess 64", _patched(dark, specular=spec(0.5, 64))),
            ("strength 1.5, shininess 64", _patched(dark, specular=spec(1.5, 64))),
        ],
        "gradient": [
            ("base: tone, outline default", base),
            ("tone [[0,0.05],[0.3,1]]", _patched(base, gradient={"tone": edges})),
            ("outline flat [[0,1],[1,1]]", _patched(base, gradient={"outline": [[0, 1], [1, 1]]})),
            ("outline [[0.5,0],[0.7,1]]", _patched(base, gradient={"outline": sharp})),
        ],
        "position": [
            ("position off", preset),
            ("view [0,0,-1]: near fades", _patched(preset, position=fade("view", [0, 0, -1]))),
            ("object [0,1,0]: bottom fades", _patched(preset, position=fade("object", [0, 1, 0]))),
        ],
        "depth-cue": [
            ("depth cue off", base),
            ("on (default colours)", _patched(base, {"depth_cue": {"enabled": True}})),
            ("near [1,1,1], far [0.2,0.3,0.9]", _patched(base, {"depth_cue": strong_cue})),
        ],
        "light": [
            ("light [-0.4,0.5,1]", base),
            ("light [1,0,0.3]", _patched(base, {"light": [1, 0, 0.3]})),
            ("light [0,-1,0.3]", _patched(base, {"light": [0, -1, 0.3]})),
        ],
        "sampling": [
            (f"sampling {k:g}", _patched(base, {"sampling": k})) for k in (4.0, 2.0, 1.0, 0.5)
        ],
        "background": [
            (f"background {b}", _patched(base, {"background": b}))
            for b in ([1, 1, 1], [0, 0, 0], [0.2, 0.3, 0.45])
        ],
        "clip": [
            ("no clip planes", preset, {}),
            ("[1,0,0,0]: x <= 0", preset, {"clip": [[1, 0, 0, 0]]}),
            ("[1.2,1.4,2.4,0]: far half", preset, {"clip": [[1.2, 1.4, 2.4, 0]]}),
            ("2 planes: |y| <= 0.08", preset, {"clip": [[0, 1, 0, 0.08], [0, -1, 0, 0.08]]}),
        ],
        "classification": [
            (name + label, _patched(base, {"classification": name}), view)
            for label, view in (("", {}), (", close-up", CLOSE_UP))
            for name in ("corners", "interpolated")
        ],
        "sets": [
            ("1 set: inner", {**illus, "sets": [inner]}),
            ("1 set: shell", {**illus, "sets": [shell]}),
            ("2 sets: inner + shell", illus),
        ],
    }


def _labelled(rgb: np.ndarray, text: str) -> np.ndarray:
    """``rgb`` with a white band below it holding ``text``."""
    h, w = rgb.shape[:2]
    im = Image.new("RGB", (w, h + LABEL_BAND), (255, 255, 255))
    im.paste(Image.fromarray(rgb), (0, 0))
    ImageDraw.Draw(im).text((4, h + 2), text, fill=(20, 20, 20))
    return np.asarray(im)


def render_features(
    out: Path,
    ctx: Any = None,
    source: str = FEATURE_SOURCE,
    brick: int = FEATURE_BRICK,
    size: int = FEATURE_SIZE,
    groups: list[str] | None = None,
) -> dict[str, list[tuple[str, np.ndarray]]]:
    """Render the feature strips as ``out/feature_<group>.png``.

    Returns, per group, the panels' labels and unlabelled 8-bit images.
    """
    path = resolve(source, 1, brick, progress=False, curvature=True)  # (the contours strip)
    view = View.from_dict({"size": [size, size], **FEATURE_VIEW})
    done: dict[str, list[tuple[str, np.ndarray]]] = {}
    with OfflineRenderer(path, ctx) as offline:
        strips = feature_panels(offline.meta)
        unknown = sorted(set(groups or []) - set(strips))
        if unknown:
            raise UserError(f"unknown feature group(s) {unknown} (known: {', '.join(strips)})")
        for group, panels in strips.items():
            if groups is not None and group not in groups:
                continue
            images = []
            for label, doc, *view_patch in panels:
                v = view.patch(view_patch[0]) if view_patch else view
                image, pal = offline.render(Style.from_dict(doc), v)
                images.append((label, to_rgb8(image, pal.background)))
            row = np.concatenate([_labelled(rgb, text) for text, rgb in images], axis=1)
            Image.fromarray(row).save(out / f"feature_{group}.png", optimize=True)
            done[group] = images
    return done


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cluster.gallery", description=__doc__)
    parser.add_argument("out", type=Path, help="folder for the PNGs (e.g. docs/gallery)")
    parser.add_argument(
        "--features", action="store_true", help="only the feature strips (feature_<group>.png)"
    )
    parser.add_argument(
        "--group",
        action="append",
        default=None,
        metavar="NAME",
        help="only this feature group (repeatable), e.g. --group tone",
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    ctx = create_context()
    montage_done = False
    later: list[tuple[str, np.ndarray]] = []
    try:
        try:
            strips = render_features(args.out, ctx, groups=args.group)
        except UserError as exc:
            print(f"gallery: {exc}", file=sys.stderr)
            return 2
        print(f"gallery: {len(strips)} feature strips", file=sys.stderr)
        if args.features:
            return 0
        for name, (source, view_patch) in VOLUMES.items():
            if not source.startswith("builtin:"):
                if not (DATA / source).is_file():
                    print(
                        f"gallery: skipping {name}: {source} not in ../shared/data", file=sys.stderr
                    )
                    continue
                source = str(DATA / source)
            images = render_volume(name, source, view_patch, args.out, ctx)
            print(f"gallery: {name}: {len(images)} presets", file=sys.stderr)
            if name == FOREHEAD[0]:
                print(f"gallery: forehead_{name}.png", file=sys.stderr)
            if name in LATER_PRESETS_ON:
                later += [(f"{p} ({name})", rgb) for p, rgb in images if p not in presets.figure8()]
            if name in FIGURE8 and not montage_done:
                fig8 = [(p, rgb) for p, rgb in images if p in presets.figure8()]
                save_row(fig8, args.out / f"figure8_{name}.png")
                montage_done = True
        if later:
            save_row(later, args.out / "presets_later.png", SIZE // 2)
    finally:
        ctx.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
