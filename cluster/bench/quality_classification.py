"""Benchmark ``quality``, the classifications: ``corners`` and ``interpolated`` against the
continuous model (docs/contract.md#classification).

For each dataset of :data:`DATASETS` (those present) and preset, at 512^2, the
reference is the float64 frame of the continuous interpolated model on the
input's own voxels (:mod:`cluster.reference.continuous`), and the CPU
backend's frames of the same style with ``classification`` ``corners`` and
``interpolated`` (:class:`cluster.offline.OfflineRenderer`, backend ``cpu``,
the gallery's aligned brick, :func:`cluster.gallery.aligned_brick`) are scored
against it by PSNR and SSIM (RGB over the background, float)::

    corners        the paper's classification (palettes at the 8 texel neighbours, blended)
    interpolated   the texel data blended first, classified once

The continuous reference is the ``interpolated`` model itself, unquantised, so
``corners`` is scored there for its model's difference as well as its
quantisation. Both are therefore also scored against the ``corners`` model's
own float64 frame (:func:`cluster.reference.exact.render_exact` on the input's
voxels, every prep source off but the style's sampling): records carry
``reference`` ``"continuous"`` or ``"corners_exact"``; the headlines and the bar
are the continuous ones.

Every frame is one unjittered pass (seed 0) on the style's own plane lattice,
the reference included, so the scores measure classification and quantisation,
not sampling. The bar: **interpolated >= corners + 3 dB PSNR on the VHF head**
(PSNR of the mean MSE over the presets). The figure puts the VHF head's
forehead side by side, corners | interpolated | reference (preset ``tone``).
``run(quick=True)``: the built-in phantom at 48^3, 96 x 96 pixels.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from cluster.bench.image_metrics import mse, psnr, ssim
from cluster.bench.report import Headline
from cluster.gallery import DATA, VOLUMES, aligned_brick
from cluster.offline import OfflineRenderer
from cluster.protocol.quality import Quality
from cluster.reference.continuous import render_continuous
from cluster.reference.exact import render_exact
from cluster.reference.exact_grid import Sources, input_grid
from cluster.style import View
from cluster.style import presets as preset_docs
from cluster.volume import load, resolve

DATASETS = ("vhf_head_ct", "bunny_ct", "carotid_mra", "neghip_sim")
MODES = ("corners", "interpolated")
REFERENCES = ("continuous", "corners_exact")
SIZE = 512
BAR_DB = 3.0
HEAD = "vhf_head_ct"
#: The forehead in the VHF head's frame (rows, columns as fractions of the frame), preset tone.
FOREHEAD = ((0.12, 0.31), (0.37, 0.63))
FIGURE_PRESET = "tone"
QUICK = {"phantom": ("builtin:phantom@48", {"eye": [1.2, 1.4, 2.4]})}
_CROPS: dict[str, np.ndarray] = {}  # the forehead strip for plot(), by file stem


def over_background(image: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA over the background, clipped to [0, 1] (float RGB, the metrics' input)."""
    a = np.asarray(image, dtype=np.float64)
    return np.clip(a[..., :3] + (1.0 - a[..., 3:4]) * np.asarray(background, float), 0.0, 1.0)


def _volumes(quick: bool, datasets: list[str] | None) -> dict[str, tuple[str, dict]]:
    if quick:
        return dict(QUICK)
    found = {}
    for name in DATASETS:
        if datasets and name not in datasets:
            continue
        source, patch = VOLUMES[name]
        if (DATA / source).is_file():
            found[name] = (str(DATA / source), patch)
        else:
            print(f"bench quality: skipping {name}: {source} not found", file=sys.stderr)
    return found


def _strip(images: list[np.ndarray], labels: list[str], zoom: int = 3) -> np.ndarray:
    """Images side by side, each magnified ``zoom`` times (nearest) and labelled, 4 px apart."""
    tiles = []
    for img, text in zip(images, labels, strict=True):
        big = np.repeat(np.repeat(np.rint(img * 255).astype(np.uint8), zoom, 0), zoom, 1)
        im = Image.fromarray(big)
        ImageDraw.Draw(im).text((6, 4), text, fill=(20, 20, 20))  # on the presets' white
        tiles += [np.asarray(im), np.full((big.shape[0], 4, 3), 255, np.uint8)]
    return np.concatenate(tiles[:-1], axis=1)


def run_dataset(name: str, source: str, patch: dict, presets: list[str], size: int) -> list[dict]:
    """Both classifications of every preset of one dataset, scored against the continuous frame."""
    volume = load(source, progress=False)
    brick = aligned_brick(source)
    path = resolve(source, 1, brick, progress=False)
    view = View.from_dict({"size": [size, size], **patch})
    grid = input_grid(volume.data, volume.spacing_zyx)
    records: list[dict] = []
    with OfflineRenderer(path, backend="cpu") as offline:
        meta = offline.meta
        for preset in presets:
            style = preset_docs.get(preset, meta)
            refs, seconds = {}, {}
            for ref_name in REFERENCES:
                t0 = time.perf_counter()
                if ref_name == "continuous":
                    ref, pal = render_continuous(grid, style, view, meta)
                else:
                    ref, pal = render_exact(grid, style, view, meta, Sources.only("spacing"))
                    grid.forget()
                seconds[ref_name] = time.perf_counter() - t0
                refs[ref_name] = over_background(ref, pal.background)
            shown = {"reference": refs["continuous"]}
            for mode in MODES:
                t0 = time.perf_counter()
                img, _ = offline.render_pass(
                    dataclasses.replace(style, classification=mode), view, Quality()
                )
                t_frame = time.perf_counter() - t0
                rgb = over_background(img, pal.background)
                shown[mode] = rgb
                for ref_name, ref_rgb in refs.items():
                    p = psnr(ref_rgb, rgb)
                    records.append(
                        {
                            "dataset": name,
                            "preset": preset,
                            "mode": mode,
                            "reference": ref_name,
                            "brick": brick,
                            "psnr_db": p if math.isfinite(p) else None,
                            "ssim": ssim(ref_rgb, rgb),
                            "mse": mse(ref_rgb, rgb),
                            "frame_s": t_frame,
                            "reference_s": seconds[ref_name],
                        }
                    )
            if preset == FIGURE_PRESET and name in (HEAD, *QUICK):
                (r0, r1), (c0, c1) = FOREHEAD
                rows = slice(int(r0 * size), int(r1 * size))
                cols = slice(int(c0 * size), int(c1 * size))
                order = [*MODES, "reference"]
                crops = [shown[k][rows, cols] for k in order]
                _CROPS[f"quality_classification_{name}_forehead"] = _strip(crops, order)
            print(
                f"bench quality: classification {name} {preset}: references "
                f"{seconds['continuous']:.0f} s, {seconds['corners_exact']:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    return records


def run(
    quick: bool = False,
    datasets: list[str] | None = None,
    presets: list[str] | None = None,
    size: int | None = None,
) -> dict:
    """PSNR / SSIM records of both classifications (see the module docstring)."""
    presets = presets or (["tone", "tone-silhouette"] if quick else preset_docs.names())
    size = size or (96 if quick else SIZE)
    volumes = _volumes(quick, datasets)
    t0 = time.perf_counter()
    records: list[dict] = []
    for name, (source, patch) in volumes.items():
        records += run_dataset(name, source, patch, presets, size)
    return {
        "size": size,
        "presets": presets,
        "datasets": list(volumes),
        "modes": list(MODES),
        "backend": "cpu",
        "records": records,
        "seconds": time.perf_counter() - t0,
    }


def mean_psnr(records: list, **match: Any) -> float | None:
    """PSNR of the mean MSE over the matching records (None: none, or identical frames)."""
    vals = [r["mse"] for r in records if all(r.get(k) == v for k, v in match.items())]
    if not vals or float(np.mean(vals)) == 0:
        return None
    return 10 * math.log10(1 / float(np.mean(vals)))


def headlines(results: dict) -> list[Headline]:
    """Per dataset: interpolated against corners (PSNR of the mean MSE); the bar on the VHF head."""
    recs, heads = results["records"], []
    for name in results["datasets"]:
        interp = mean_psnr(recs, dataset=name, mode="interpolated", reference="continuous")
        corners = mean_psnr(recs, dataset=name, mode="corners", reference="continuous")
        gain = None if interp is None or corners is None else interp - corners
        bar = f"interpolated >= corners + {BAR_DB:g} dB" if name == HEAD else ""
        heads.append(
            Headline(
                name=f"PSNR of interpolated vs the continuous model, {name}, mean MSE over presets",
                value=interp,
                unit="dB",
                baseline="corners",
                baseline_value=corners,
                bar=bar,
                passed=(gain is not None and gain >= BAR_DB) if bar else None,
                note="" if gain is None else f"gain {gain:+.1f} dB",
            )
        )
    return heads


def _cell(recs: list, **match: Any) -> str:
    """``PSNR / SSIM``: PSNR of the mean MSE and the mean SSIM of the matching records."""
    p = mean_psnr(recs, **match)
    rows = [r["ssim"] for r in recs if all(r.get(k) == v for k, v in match.items())]
    return f"{'inf' if p is None else f'{p:.1f}'} / {np.mean(rows):.3f}"


def markdown(results: dict) -> str:
    """Per dataset and preset: PSNR (dB) / SSIM of each classification against each reference."""
    recs = results["records"]
    lines = [
        "| dataset | preset | corners | interpolated | gain (dB) "
        "| vs the corners model: corners | interpolated |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in results["datasets"]:
        for preset in [*results["presets"], None]:
            match = {"dataset": name, **({"preset": preset} if preset else {})}
            cont = {"reference": "continuous", **match}
            a = mean_psnr(recs, **cont, mode="interpolated")
            b = mean_psnr(recs, **cont, mode="corners")
            cells = [_cell(recs, **cont, mode=m) for m in MODES]
            cells.append("-" if a is None or b is None else f"{a - b:+.1f}")
            cells += [_cell(recs, **match, reference="corners_exact", mode=m) for m in MODES]
            lines.append(f"| {name} | {preset or '**all**'} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def merge(parts: list[dict]) -> dict:
    """One results dict from runs of a dataset each."""
    out = dict(parts[0])
    out["datasets"] = [d for p in parts for d in p["datasets"]]
    out["records"] = [r for p in parts for r in p["records"]]
    out["seconds"] = sum(p["seconds"] for p in parts)
    return out


def plot(results: dict, out_dir: Path) -> list[Path]:
    """The forehead strips (corners | interpolated | reference) of this process's run."""
    paths = []
    for stem, strip in _CROPS.items():
        path = out_dir / f"{stem}.png"
        Image.fromarray(strip).save(path, optimize=True)
        paths.append(path)
    return paths


if __name__ == "__main__":
    # python -m cluster.bench.quality_classification OUT_DIR [DATASET ...] [--quick]:
    # this part alone (quality_classification.json, the forehead strip, the table on stdout)
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m cluster.bench.quality_classification")
    ap.add_argument("out", type=Path)
    ap.add_argument("datasets", nargs="*")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--presets", default=None)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    res = run(a.quick, a.datasets or None, a.presets.split(",") if a.presets else None)
    (a.out / "quality_classification.json").write_text(json.dumps(res, indent=1))
    plot(res, a.out)
    print(markdown(res))
    for h in headlines(res):
        print(h)
