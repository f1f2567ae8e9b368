"""Benchmark ``quality``: the product's frames against a float64 reference, error by source.

For each gallery dataset (:data:`cluster.gallery.VOLUMES`, those present) and
preset, the *exact* frame (:mod:`cluster.reference.exact`: the unquantised
input on its own grid, exact central-difference normals, sampling 1/8) is the
reference, and every other frame is scored against it by PSNR and SSIM
(:mod:`cluster.bench.image_metrics`, RGB over the background, float)::

    product@B       all five sources on, brick B^3 (numpy; equals the GL frame)
    product16@B     the same with a 16-bit octahedral direction code (the proposed fix)
    gl@B            the GL renderer's frame (when EGL is available)
    alone:S         only source S on (resampling: alone:resampling@B; codebook16: the 16-bit code)
    without:S@B     the product with source S off: what removing S would gain

The sources are ``scalars`` (8-bit Lloyd-Max), ``magnitude`` (8-bit |grad|),
``codebook`` (240 directions), ``resampling`` (the B^3 brick grid) and
``spacing`` (the style's sampling instead of 1/8). ``run(quick=True)``: the
built-in phantom at 48^3, 64 x 64 pixels, two presets, brick 32.

In the same run, :mod:`cluster.bench.quality_classification` scores the CPU
backend's ``corners`` and ``interpolated`` frames against the continuous
model (``results["classification"]``, its headlines first, the forehead strip).
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from cluster.bench import quality_classification
from cluster.bench.image_metrics import mse, psnr, ssim
from cluster.bench.quality_classification import over_background
from cluster.bench.report import Headline, pyplot, save_figure
from cluster.gallery import DATA, VOLUMES
from cluster.offline import OfflineRenderer
from cluster.reference.exact import REFERENCE_SAMPLING, compiled_available, render_exact
from cluster.reference.exact_classify import _lights, curve, octahedral
from cluster.reference.exact_grid import SOURCES, Sources, brick_grid, input_grid
from cluster.style import Camera, Style, View, build_palettes
from cluster.style import presets as preset_docs
from cluster.style.palettes import silhouette_curve
from cluster.volume import direction_index, directions, load, open_prepared, resolve
from cluster.volume.codebook import random_directions

SIZE = 256
BRICKS = (128, 256)  # the gallery's brick and the default one
QUICK = {"datasets": {"phantom": ("builtin:phantom@48", {"eye": [1.2, 1.4, 2.4]})}}
_IMAGES: dict[str, np.ndarray] = {}  # comparison strips for plot(), by file stem


def _volumes(quick: bool) -> dict[str, tuple[str, dict]]:
    if quick:
        return QUICK["datasets"]
    found = {}
    # vhf_head_ct first: docs/performance.md's quality figures lead with it
    order = sorted(VOLUMES, key=lambda n: n != "vhf_head_ct")
    for name in order:
        source, patch = VOLUMES[name]
        if source.startswith("builtin:"):
            found[name] = (source, patch)
        elif (DATA / source).is_file():
            found[name] = (str(DATA / source), patch)
        else:
            print(f"bench quality: skipping {name}: {source} not found", file=sys.stderr)
    return found


def _gl_frames(path: str, styles: dict, view: Any) -> dict[str, np.ndarray] | None:
    """The GL renderer's premultiplied frame per preset, or None without EGL."""
    try:
        with OfflineRenderer(path) as offline:
            return {name: offline.render(style, view)[0] for name, style in styles.items()}
    except Exception as exc:  # no EGL here: the numpy product frame stands in
        print(f"bench quality: no GL frames ({exc!r})", file=sys.stderr)
        return None


def _score(records: list, ref: np.ndarray, img: np.ndarray, **fields: Any) -> None:
    p = psnr(ref, img)
    records.append(
        {
            **fields,
            "psnr_db": p if math.isfinite(p) else None,
            "ssim": ssim(ref, img),
            "mse": mse(ref, img),
        }
    )


def run_dataset(
    name: str, source: str, patch: dict, presets: list[str], bricks: tuple[int, ...], size: int
) -> list[dict]:
    """Every variant of every preset of one dataset, scored against its exact frame."""
    volume = load(source, progress=False)
    metas, paths = {}, {}
    for b in bricks:
        paths[b] = resolve(source, 1, b, progress=False)
        with open_prepared(paths[b]) as pf:
            metas[b] = pf.meta
    meta = metas[bricks[0]]
    view = View.from_dict({"size": [size, size], **patch})
    styles = {p: preset_docs.get(p, meta) for p in presets}
    fine = input_grid(volume.data, volume.spacing_zyx)
    coarse = {b: brick_grid(volume.data, metas[b]) for b in bricks}
    gl = {b: _gl_frames(str(paths[b]), styles, view) for b in bricks}
    records: list[dict] = []
    for preset, style in styles.items():
        t0 = time.perf_counter()
        exact, pal = render_exact(fine, style, view, meta, Sources())
        bg = pal.background
        ref = over_background(exact, bg)
        base = {"dataset": name, "preset": preset}

        def score(variant: str, image: np.ndarray, ref=ref, bg=bg, base=base, **extra: Any):
            _score(records, ref, over_background(image, bg), **base, variant=variant, **extra)

        for s in SOURCES:
            if s != "resampling":
                img, _ = render_exact(fine, style, view, meta, Sources.only(s))
                score(f"alone:{s}", img, source=s, brick=None)
        img, _ = render_exact(fine, style, view, meta, Sources.only("codebook"), codebook="oct16")
        score("alone:codebook16", img, source="codebook16", brick=None)
        for b in bricks:
            grid, m = coarse[b], metas[b]
            product, _ = render_exact(grid, style, view, m, Sources.product())
            score(f"product@{b}", product, source=None, brick=b)
            img, _ = render_exact(grid, style, view, m, Sources.product(), codebook="oct16")
            score(f"product16@{b}", img, source="codebook16", brick=b)
            frames = gl[b]
            if frames is not None:
                score(f"gl@{b}", frames[preset], source=None, brick=b)
            img, _ = render_exact(grid, style, view, m, Sources.only("resampling"))
            score(f"alone:resampling@{b}", img, source="resampling", brick=b)
            for s in SOURCES:
                g = fine if s == "resampling" else grid
                img, _ = render_exact(g, style, view, m, Sources.product().without(s))
                score(f"without:{s}@{b}", img, source=s, brick=b)
            if preset == "tone" and b == bricks[0]:
                shown = over_background(product, bg)
                diff = np.clip(np.abs(shown - ref).max(axis=2, keepdims=True) * 4, 0, 1)
                strip = np.concatenate([ref, shown, np.repeat(1 - diff, 3, 2)], axis=1)
                _IMAGES[f"quality_{name}_{preset}"] = strip
        for grid in (fine, *coarse.values()):
            grid.forget()
        print(
            f"bench quality: {name} {preset} in {time.perf_counter() - t0:.0f} s",
            file=sys.stderr,
            flush=True,
        )
    return records


def _oct_table() -> np.ndarray:
    """The 65536 directions of the 16-bit octahedral code, decoded (index = u + 256 v)."""
    u = np.arange(256) / 255 * 2 - 1
    fx, fy = (a.ravel() for a in np.meshgrid(u, u))
    n = np.stack([fx, fy, 1 - np.abs(fx) - np.abs(fy)], axis=1)
    t = np.maximum(-n[:, 2], 0.0)[:, None]
    n[:, :2] -= np.where(n[:, :2] >= 0, t, -t)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _oct_palettes(style: Any, cam: Any, normals: np.ndarray) -> np.ndarray:
    """Per set, the direction palettes at 65536 normals as (K, 2, 65536, 4) float32:
    [tone rgb, sil] and [spec rgb, 0] (what a per-frame upload of the design would hold)."""
    sets = style.enabled_sets
    ndl, ndv, ndh = (normals @ _lights(style, cam).T).T
    # below 1e-3 the lobe is < 1e-24 at shininess >= 8: zero it rather than compute
    # denormals, which cost ~50x on x86
    lit = np.where(ndh > 1e-3, ndh, 0.0)
    out = np.zeros((len(sets), 2, len(normals), 4), np.float32)
    for i, rs in enumerate(sets):
        out[i, 0, :, :3] = curve(rs.tone.keys, ndl)
        sil = rs.silhouette
        out[i, 0, :, 3] = silhouette_curve(np.abs(ndv), sil.width, sil.fade, sil.opacity)
        sp = rs.specular
        out[i, 1, :, :3] = (sp.strength * np.power(lit, sp.shininess))[:, None] * sp.color
    return out


def design_costs(quick: bool = False, repeats: int = 5) -> dict:
    """Time and memory of the 16-bit direction code against the 240 codebook, side by side.

    Per-frame palette build for 1, 2 and 8 sets (numpy, median of ``repeats``),
    the prep-time encoding of a million gradient directions, and the bytes each
    layout adds (palette texture per set, prepared file per texel).
    """

    def median_time(fn: Any) -> float:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return float(np.median(times))

    view = View()
    cam = Camera.from_view(view)
    meta = type("Meta", (), {"levels": np.arange(256.0), "directions": directions(),
                             "dref": 1 / 256, "radius": 0.87})()  # fmt: skip
    normals = _oct_table()
    palettes = {}
    for k in (1, 2, 8):
        style = Style.from_dict({"sets": [{"name": f"s{i}"} for i in range(k)]})
        palettes[k] = {
            "build_palettes_240_s": median_time(lambda s=style: build_palettes(s, view, meta, cam)),
            "oct16_direction_tables_s": median_time(lambda s=style: _oct_palettes(s, cam, normals)),
        }
    vectors = random_directions(100_000 if quick else 1_000_000, seed=5)
    return {
        "palettes_by_sets": palettes,
        "encode_vectors": len(vectors),
        "encode_240_s": median_time(lambda: direction_index(vectors)),
        "encode_oct16_s": median_time(lambda: octahedral(vectors)),
        "palette_bytes_per_set_240": 256 * 4 * 4 * 3,  # tone, sil, spec rows of 256 RGBA f32
        "palette_bytes_per_set_oct16": 2 * 65536 * 4 * 4,  # two 256 x 256 RGBA f32 textures
        "file_bytes_per_texel": {"240": 3, "oct16": 4},
        "gpu_bytes_per_texel": {"240": 4, "oct16": 4},  # RGBA8: a is spare with the 240 code
    }


def run(
    quick: bool = False,
    datasets: list[str] | None = None,
    presets: list[str] | None = None,
    bricks: tuple[int, ...] | None = None,
    size: int | None = None,
) -> dict:
    """PSNR / SSIM records of every variant (see the module docstring)."""
    presets = presets or (["tone", "tone-silhouette"] if quick else preset_docs.names())
    bricks = bricks or ((32,) if quick else BRICKS)
    size = size or (64 if quick else SIZE)
    volumes = _volumes(quick)
    if datasets:
        volumes = {k: v for k, v in volumes.items() if k in datasets}
    load_before = os.getloadavg()
    records: list[dict] = []
    t0 = time.perf_counter()
    for name, (source, patch) in volumes.items():
        records += run_dataset(name, source, patch, presets, bricks, size)
    # corners and interpolated against the continuous model, at 512^2 (its own sizes)
    classes = quality_classification.run(quick, datasets)
    return {
        "size": size,
        "bricks": list(bricks),
        "presets": presets,
        "datasets": list(volumes),
        "sources": list(SOURCES),
        "reference_sampling": REFERENCE_SAMPLING,
        "compiled": compiled_available(),
        "records": records,
        "classification": classes,
        "design": design_costs(quick),
        "seconds": time.perf_counter() - t0,
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
    }


def _mean_psnr(records: list, **match: Any) -> float | None:
    """PSNR of the mean MSE over the matching records (as the docs' tables)."""
    vals = [r["mse"] for r in records if all(r.get(k) == v for k, v in match.items())]
    if not vals or float(np.mean(vals)) == 0:
        return None
    return 10 * math.log10(1 / float(np.mean(vals)))


def dominant(records: list, dataset: str, brick: int) -> tuple[str, float]:
    """The source whose removal lowers the product's MSE most, and the fraction it removes."""
    prod = {
        r["preset"]: r["mse"]
        for r in records
        if r["dataset"] == dataset and r["variant"] == f"product@{brick}"
    }
    gain: dict[str, float] = {}
    for r in records:
        if r["dataset"] == dataset and r["variant"].startswith("without:") and r["brick"] == brick:
            gain[r["source"]] = gain.get(r["source"], 0.0) + prod[r["preset"]] - r["mse"]
    total = sum(prod.values())
    if not gain:
        return "-", 0.0
    best = max(gain, key=lambda s: gain[s])
    return best, (gain[best] / total if total > 0 else 0.0)


def headlines(results: dict) -> list:
    """Per dataset and brick: PSNR of the product and the source whose removal gains most."""
    recs = results["records"]
    heads = quality_classification.headlines(results["classification"])
    for name in results["datasets"]:
        for b in results["bricks"]:
            best, frac = dominant(recs, name, b)
            if best == "-":  # this dataset was not run at this brick
                continue
            heads.append(
                Headline(
                    name=f"PSNR of the product vs exact, {name}, brick {b}, mean MSE over presets",
                    value=_mean_psnr(recs, dataset=name, variant=f"product@{b}"),
                    unit="dB",
                    baseline=f"without {best}",
                    baseline_value=_mean_psnr(recs, dataset=name, variant=f"without:{best}@{b}"),
                    note=f"largest source: {best} ({100 * frac:.0f} % of the MSE)",
                )
            )
    return heads


def _cell(records: list, **match: Any) -> str:
    """``PSNR / SSIM`` of the mean MSE and mean SSIM over the matching records."""
    rows = [r for r in records if all(r.get(k) == v for k, v in match.items())]
    if not rows:
        return "-"
    m = float(np.mean([r["mse"] for r in rows]))
    p = "inf" if m == 0 else f"{10 * math.log10(1 / m):.1f}"
    return f"{p} / {np.mean([r['ssim'] for r in rows]):.3f}"


def markdown(results: dict, by_preset: bool = False) -> str:
    """Tables for docs/performance.md: PSNR (dB, of the mean MSE) / mean SSIM against exact."""
    recs, bricks = results["records"], results["bricks"]
    alone = [s for s in results["sources"] if s != "resampling"] + ["codebook16"]
    head = ["dataset", *(["preset"] if by_preset else [])]
    cols = [f"product@{b}" for b in bricks] + [f"product16@{b}" for b in bricks]
    cols += [f"alone:{s}" for s in alone] + [f"alone:resampling@{b}" for b in bricks]
    lines = ["| " + " | ".join(head + cols) + " |", "|" + "---|" * (len(head) + len(cols))]
    keys = (
        [(n, p) for n in results["datasets"] for p in results["presets"]]
        if by_preset
        else [(n, None) for n in results["datasets"]]
    )
    for name, preset in keys:
        match = {"dataset": name, **({"preset": preset} if preset else {})}
        cells = [_cell(recs, **match, variant=c) for c in cols]
        lines.append("| " + " | ".join([name, *([preset] if preset else []), *cells]) + " |")
    lines += ["", "| dataset | brick | product | " + " | ".join(
        f"without {s}" for s in results["sources"]) + " | largest |", "|" + "---|" * (
        4 + len(results["sources"]))]  # fmt: skip
    for name in results["datasets"]:
        for b in bricks:
            cells = [
                _cell(recs, dataset=name, variant=f"without:{s}@{b}") for s in results["sources"]
            ]
            best, frac = dominant(recs, name, b)
            prod = _cell(recs, dataset=name, variant=f"product@{b}")
            row = [name, str(b), prod, *cells, f"{best} ({100 * frac:.0f} % of the MSE)"]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def merge(parts: list[dict]) -> dict:
    """One results dict from runs of a dataset each (``python -m cluster.bench.quality``)."""
    out = dict(parts[0])
    for key in ("datasets", "records", "presets", "bricks"):
        seen: list = []
        for p in parts:
            seen += [x for x in p[key] if key == "records" or x not in seen]
        out[key] = seen
    out["bricks"] = sorted(out["bricks"])
    out["classification"] = quality_classification.merge([p["classification"] for p in parts])
    out["seconds"] = sum(p["seconds"] for p in parts)
    out["loadavg_before"] = [p["loadavg_before"] for p in parts]
    out["loadavg_after"] = [p["loadavg_after"] for p in parts]
    return out


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()
    recs, paths = results["records"], []
    for b in results["bricks"]:
        fig, ax = plt.subplots(figsize=(7.5, 3.8))
        names, srcs = results["datasets"], results["sources"]
        width = 0.8 / (len(srcs) + 1)
        x = np.arange(len(names))
        prod = [_mean_psnr(recs, dataset=n, variant=f"product@{b}") or 0 for n in names]
        ax.bar(x, prod, width, label="product", color="black")
        for i, s in enumerate(srcs):
            alone = f"alone:{s}@{b}" if s == "resampling" else f"alone:{s}"
            vals = [_mean_psnr(recs, dataset=n, variant=alone) or 0 for n in names]
            ax.bar(x + (i + 1) * width, vals, width, label=f"{s} alone")
        ax.set_xticks(x + 0.4 - width / 2, names, rotation=15, fontsize=8)
        ax.set_ylabel("PSNR vs exact (dB, mean of presets)")
        ax.set_title(f"quality: each source alone vs the product (brick {b}^3)")
        ax.legend(fontsize=7, ncol=3)
        fig.tight_layout()
        paths.append(save_figure(fig, out_dir / f"quality_psnr_b{b}.png"))
    for stem, strip in _IMAGES.items():
        path = out_dir / f"{stem}.png"
        Image.fromarray(np.rint(strip * 255).astype(np.uint8)).save(path, optimize=True)
        paths.append(path)
    return paths + quality_classification.plot(results["classification"], out_dir)


if __name__ == "__main__":
    # python -m cluster.bench.quality OUT_DIR [DATASET ...] [--presets a,b] [--bricks 128,256]:
    # one part of a full run (quality_part.json + strips), a dataset at a time
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m cluster.bench.quality")
    ap.add_argument("out", type=Path)
    ap.add_argument("datasets", nargs="*")
    ap.add_argument("--presets", default=None)
    ap.add_argument("--bricks", default=None)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    part = run(
        False,
        datasets=a.datasets or None,
        presets=a.presets.split(",") if a.presets else None,
        bricks=tuple(int(b) for b in a.bricks.split(",")) if a.bricks else None,
    )
    (a.out / "quality_part.json").write_text(json.dumps(part, indent=1))
    plot(part, a.out)
