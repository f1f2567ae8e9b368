"""``python -m cluster.gallery docs/gallery`` (``make gallery``): example images.

Renders the five presets (the Figure 8 sequence of Lum & Ma: plain, tone,
tone-silhouette, depth-cue, illustration) on the built-in phantom and on each
real volume found in ``../shared/data`` (missing ones are skipped), as small
PNGs ``<volume>_<preset>.png``, plus ``figure8_<volume>.png``: a labelled
montage of the sequence on a real CT, for the README.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
BRICK = 128
SIZE = 256
# Eye per volume (world space): CTs are stored with z along the body axis.
VOLUMES = {
    "phantom": ("builtin:phantom@96", {"eye": [1.2, 1.4, 2.4]}),
    "vhf_head_ct": ("vhf_head_ct.h5", {"eye": [0.0, -3.0, 0.4], "up": [0, 0, 1]}),
    "bunny_ct": ("bunny_ct.h5", {"eye": [2.4, -0.8, 1.6], "up": [0, 0, 1]}),
    "headsq_quarter_ct": ("headsq_quarter_ct.h5", {"eye": [0.0, -3.0, 0.4], "up": [0, 0, 1]}),
    "carotid_mra": ("carotid_mra.h5", {"eye": [0.6, -2.6, 1.2], "up": [0, 0, 1]}),
    "neghip_sim": ("neghip_sim.h5", {"eye": [1.6, 1.2, 2.2]}),
}
FIGURE8 = ("vhf_head_ct", "bunny_ct", "headsq_quarter_ct")


def _label(rgb: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(rgb)
    ImageDraw.Draw(im).text((6, 4), text, fill=(20, 20, 20))
    return np.asarray(im)


def render_volume(name: str, source: str, view_patch: dict, out: Path, ctx) -> list:
    from cluster.commands.render import OfflineRenderer
    from cluster.host.encode import to_rgb8
    from cluster.style import View, presets
    from cluster.volume import resolve

    path = resolve(source, 1, BRICK, progress=False)
    view = View.from_dict({"size": [SIZE, SIZE], **view_patch})
    images = []
    with OfflineRenderer(path, ctx) as offline:
        for preset in presets.names():
            image, pal = offline.render(presets.get(preset, offline.meta), view)
            rgb = to_rgb8(image, pal.background)
            from PIL import Image

            Image.fromarray(rgb).save(out / f"{name}_{preset}.png", optimize=True)
            images.append((preset, rgb))
    return images


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cluster.gallery", description=__doc__)
    parser.add_argument("out", type=Path, help="folder for the PNGs (e.g. docs/gallery)")
    args = parser.parse_args(argv)
    from PIL import Image

    from cluster.node import create_context

    args.out.mkdir(parents=True, exist_ok=True)
    ctx = create_context()
    montage_done = False
    try:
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
            if name in FIGURE8 and not montage_done:
                row = np.concatenate([_label(rgb, p) for p, rgb in images], axis=1)
                Image.fromarray(row).save(args.out / f"figure8_{name}.png", optimize=True)
                montage_done = True
    finally:
        ctx.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
