"""Refinement passes: image error against a fine-sampling reference versus time.

For each case (volume, style) the offline renderer (P = 2 bricks, one
process) renders:

- the reference: the still at 1/8 of the style's sample spacing, unjittered;
- the plain still: sampling 1, unjittered (seed 0), the baseline;
- the refined still after k = 1..32 jittered passes (the running mean of
  :class:`cluster.style.refinement.Refinement`, as the service and
  ``npr-cluster render`` build it).

Error: RMSE and 99th percentile of |difference| in 8-bit levels of the final
RGB images. Time: one pass at the latency bench's size (512^2), so the time
to the final image of N passes is N times that (in the service each pass is
one frame). The style's default ``passes`` is the knee of this curve
(docs/performance.md, "Refinement passes").
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench import DATA
from cluster.bench.report import Headline, pyplot, save_figure
from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import Quality
from cluster.style import Style, View, presets
from cluster.style.document import DEFAULT_PASSES
from cluster.style.refinement import Refinement
from cluster.volume import resolve

PASSES = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32)
#: (file in ../shared/data, style preset or "default")
CASES = (
    ("bunny_ct.h5", "tone-silhouette"),
    ("bunny_ct.h5", "default"),
    ("vhf_head_ct.h5", "illustration"),
)
WORKERS = 2
EYE = [0.0, 0.6, 2.9]


def _style(preset: str, meta: Any) -> Any:
    return Style() if preset == "default" else presets.get(preset, meta)


def _errors(image: np.ndarray, ref8: np.ndarray, background: Any) -> dict[str, float]:
    d = np.abs(to_rgb8(image, background).astype(np.float64) - ref8)
    return {"rmse": float(np.sqrt((d**2).mean())), "p99": float(np.percentile(d, 99))}


def _case(volume: str, brick: int, preset: str, size: int, time_size: int) -> dict[str, Any]:
    path = resolve(volume, WORKERS, brick, progress=False)
    with OfflineRenderer(path) as off:
        style = _style(preset, off.meta)
        view = View.from_dict({"eye": EYE, "size": [size, size]})
        fine = style.patch({"sampling": style.sampling / 8})
        ref, pal = off.render_pass(fine, view, Quality())
        ref8 = to_rgb8(ref, pal.background).astype(np.float64)
        base, _ = off.render_pass(style, view, Quality())
        refinement = Refinement(max(PASSES))
        errors = {}
        for k in range(1, max(PASSES) + 1):
            image, _ = off.render_pass(style, view, refinement.next_quality())
            mean = refinement.add(image)
            if k in PASSES:
                errors[k] = _errors(mean, ref8, pal.background)
        tview = View.from_dict({"eye": EYE, "size": [time_size, time_size]})
        off.render_pass(style, tview, Quality(seed=1))  # warm-up
        times = []
        for seed in range(1, 4):
            t0 = time.perf_counter()
            off.render_pass(style, tview, Quality(seed=seed))
            times.append(time.perf_counter() - t0)
    return {
        "volume": Path(volume).name,
        "style": preset,
        "size": size,
        "unjittered": _errors(base, ref8, pal.background),
        "passes": {str(k): v for k, v in errors.items()},
        "pass_s": sorted(times)[len(times) // 2],
        "pass_s_all": times,
        "time_size": time_size,
    }


def run(quick: bool = False) -> dict[str, Any]:
    cases = []
    if quick or not (DATA / "bunny_ct.h5").is_file():
        cases.append(_case("builtin:phantom@64", 64, "tone-silhouette", 96, 128))
    else:
        for name, preset in CASES:
            if (DATA / name).is_file():
                cases.append(_case(str(DATA / name), 256, preset, 256, 512))
    return {"workers": WORKERS, "passes": list(PASSES), "cases": cases}


def gain(case: dict[str, Any], passes: int) -> float:
    """Fraction of the error reduction of the most passes that ``passes`` passes reach."""
    most = case["passes"][str(max(PASSES))]["rmse"]
    base = case["unjittered"]["rmse"]
    if base - most <= 0:
        return 1.0
    return (base - case["passes"][str(passes)]["rmse"]) / (base - most)


def headlines(results: dict[str, Any]) -> list[Headline]:
    heads = []
    for c in results["cases"]:
        where = f"{c['volume']} {c['style']} {c['size']}^2"
        n = DEFAULT_PASSES
        heads.append(
            Headline(
                name=f"RMSE vs sampling-1/8 after {n} passes, {where}",
                value=c["passes"][str(n)]["rmse"],
                unit="8-bit levels",
                baseline="unjittered still",
                baseline_value=c["unjittered"]["rmse"],
                note=f"{gain(c, n):.0%} of the reduction {max(PASSES)} passes reach "
                f"({c['passes'][str(max(PASSES))]['rmse']:.2f}); "
                f"{2 * n} passes: {gain(c, 2 * n):.0%}",
            )
        )
        heads.append(
            Headline(
                name=f"time to the final still ({n} passes), {where.rsplit(' ', 1)[0]} "
                f"{c['time_size']}^2, one process",
                value=n * c["pass_s"] * 1e3,
                unit="ms",
                baseline="one pass",
                baseline_value=c["pass_s"] * 1e3,
            )
        )
    return heads


def plot(results: dict[str, Any], out_dir: Path) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for c in results["cases"]:
        ks = [int(k) for k in c["passes"]]
        t = [k * c["pass_s"] for k in ks]
        line = ax.plot(t, [v["rmse"] for v in c["passes"].values()], marker="o", ms=3)[0]
        ax.axhline(c["unjittered"]["rmse"], color=line.get_color(), linestyle=":", lw=0.8)
        line.set_label(f"{c['volume']} {c['style']}")
    ax.set_xscale("log")
    ax.set_xlabel(f"time to the final still (s, passes x one pass at {c['time_size']}^2)")
    ax.set_ylabel("RMSE vs sampling 1/8 (8-bit levels)")
    ax.set_title("Refinement: error against time (dotted: unjittered still)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / "refine.png"
    save_figure(fig, path)
    return [path]
