"""The render suite's report: headline rows against the bars and the bar chart.

Reads the figures :func:`cluster.bench.render.run` returns: per configuration
a timing record (``frame_s``, ``median_s``, ``min_s``, ``max_s``, ``frames``).
The bars are judged on the backend ``create_renderer(backend="auto")`` picks
(``results["backend"]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench.report import Headline, pyplot, save_figure

BAR_VS_VTK_GPU = 1.0
BAR_VS_VTK_FIXED = 1.0
BAR_TWO_SETS = 1.3
BAR_EIGHT_SETS = 4.0
#: The interpolated classification's bars (docs/contract.md#classification).
BAR_INTERP_VS_VTK_FIXED = 0.6
BAR_INTERP_TWO_SETS = 1.3
BAR_INTERP_EIGHT_SETS = 3.0


def _range(rec: dict) -> str:
    """``min-max s over N frames`` of one timing record."""
    if "max_s" not in rec:  # a record that keeps its minimum only
        return f"min {rec.get('min_s', float('nan')):.3f} s"
    return f"min-max {rec['min_s']:.3f}-{rec['max_s']:.3f} s over {rec['frames']} frames"


def _chosen(results: dict) -> tuple[str, str]:
    """(results prefix, label) of the backend "auto" picks, falling back to GL."""
    if results.get("backend") == "cpu" and "cpu_1set" in results:
        return "cpu", "CPU backend"
    return "npr", "GL"


def headlines(results: dict) -> list[Headline]:
    prefix, label = _chosen(results)
    one = results[f"{prefix}_1set"]["median_s"]
    vtk = results.get("vtk", {})
    gpu, fixed = vtk.get("gpu"), vtk.get("fixed")
    heads = [
        Headline(
            f"NPR frame, 1 set, all features ({label})",
            round(one, 3),
            "s",
            "VTK fixed-point ray cast" if fixed else "",
            round(fixed["median_s"], 3) if fixed else None,
            f"<= {BAR_VS_VTK_FIXED}x VTK fixed-point",
            passed=(one <= BAR_VS_VTK_FIXED * fixed["median_s"]) if fixed else None,
            note=f"{results['volume']} {results['brick']}^3, {results['size']}^2; "
            f"ours {_range(results[f'{prefix}_1set'])}"
            + (f", VTK fixed {_range(fixed)}, view by view in turn" if fixed else ""),
        )
    ]
    for suffix, n, bar in (("2sets", 2, BAR_TWO_SETS), ("8sets", 8, BAR_EIGHT_SETS)):
        rec = results.get(f"{prefix}_{suffix}")
        if rec is None:
            continue
        heads.append(
            Headline(
                f"NPR frame, {n} sets / 1 set ({label})",
                round(rec["median_s"] / one, 2),
                "x",
                "1 set",
                round(one, 3),
                f"<= {bar}x",
                passed=rec["median_s"] <= bar * one,
                note=f"{n} sets {rec['median_s']:.3f} s, {_range(rec)}",
            )
        )
    heads += _interpolated(results, prefix, label, one, fixed)
    gl_one = results["npr_1set"]["median_s"]
    heads.append(
        Headline(
            "GL frame, 1 set, all features",
            round(gl_one, 3),
            "s",
            "VTK GPU ray cast" if gpu else "",
            round(gpu["median_s"], 3) if gpu else None,
            f"<= {BAR_VS_VTK_GPU}x VTK GPU mapper",
            passed=(gl_one <= BAR_VS_VTK_GPU * gpu["median_s"]) if gpu else None,
            note=f"{results.get('gl', 'GL')}; ours {_range(results['npr_1set'])}"
            + (f", VTK GPU {_range(gpu)}" if gpu else ""),
        )
    )
    for suffix, n in (("2sets", 2), ("8sets", 8)):
        rec = results.get(f"npr_{suffix}")
        if rec is not None:
            heads.append(
                Headline(f"GL frame, {n} sets", round(rec["median_s"], 3), "s", note=_range(rec))
            )
    if "cpu_1set" in results:
        # Beside GL: the CPU frames timed in turn with GL's (else the CPU record itself).
        cpu_rec = results.get("cpu_beside_gl", {}).get("1set", results["cpu_1set"])
        heads.append(
            Headline(
                "CPU backend frame, 1 set",
                round(cpu_rec["median_s"], 3),
                "s",
                "GL, same views",
                round(gl_one, 3),
                note=f"{results.get('cpu_threads', '?')} threads; {_range(cpu_rec)}",
            )
        )
    heads.append(
        Headline(
            "palettes for 8 sets",
            round(results["palettes_8sets_ms"], 3),
            "ms",
            bar="< 1 ms",
            passed=results["palettes_8sets_ms"] < 1.0,
        )
    )
    heads += _styles(results.get("styles", {}))
    if "halo_ms" in results:
        heads.append(
            Headline(
                "depth halo pass after the gather",
                round(results["halo_ms"], 2),
                "ms",
                bar="<= 10 ms",
                passed=results["halo_ms"] <= 10.0,
                note="host, whole frame, any P",
            )
        )
    if fixed:
        heads.append(
            Headline(
                "VTK fixed-point ray cast",
                round(fixed["median_s"], 3),
                "s",
                f"NPR, 1 set ({label})",
                round(one, 3),
                note=_range(fixed),
            )
        )
    return heads


def _styles(styles: dict[str, Any]) -> list[Headline]:
    """One row per style feature: its frame over the same frame without it (CPU backend)."""
    rows = []
    for key, rec in styles.items():
        if not isinstance(rec, dict):
            continue
        rows.append(
            Headline(
                f"style feature: {rec['label']} / without",
                round(rec["ratio"], 3),
                "x",
                "the same frame without it",
                round(rec["base_median_s"], 3),
                f"<= {rec['bar']}x",
                passed=bool(rec["passed"]),
                note=f"CPU backend, {styles.get('classification', '')}; "
                f"{rec['median_s']:.3f} s with it ({key})",
            )
        )
    return rows


def _interpolated(
    results: dict, prefix: str, label: str, corners: float, fixed: dict | None
) -> list[Headline]:
    """The interpolated classification's rows: against VTK, its set counts, against corners."""
    rec = results.get(f"{prefix}_interp_1set")
    if rec is None:
        return []
    one = rec["median_s"]
    heads = [
        Headline(
            f"NPR frame, 1 set, interpolated classification ({label})",
            round(one, 3),
            "s",
            "VTK fixed-point ray cast" if fixed else "",
            round(fixed["median_s"], 3) if fixed else None,
            f"<= {BAR_INTERP_VS_VTK_FIXED}x VTK fixed-point",
            passed=(one <= BAR_INTERP_VS_VTK_FIXED * fixed["median_s"]) if fixed else None,
            note=f"ours {_range(rec)}; the corners frame {corners:.3f} s in the same turns",
        )
    ]
    for suffix, n, bar in (
        ("2sets", 2, BAR_INTERP_TWO_SETS),
        ("8sets", 8, BAR_INTERP_EIGHT_SETS),
    ):
        more = results.get(f"{prefix}_interp_{suffix}")
        if more is None:
            continue
        heads.append(
            Headline(
                f"NPR frame, {n} sets / 1 set, interpolated ({label})",
                round(more["median_s"] / one, 2),
                "x",
                "1 set, interpolated",
                round(one, 3),
                f"<= {bar}x",
                passed=more["median_s"] <= bar * one,
                note=f"{n} sets {more['median_s']:.3f} s, {_range(more)}",
            )
        )
    heads.append(
        Headline(
            f"interpolated / corners, 1 set ({label})",
            round(one / corners, 2),
            "x",
            "corners, 1 set",
            round(corners, 3),
        )
    )
    return heads


#: The configurations of the plot: (label, path in the results, ours?).
CONFIGS = (
    ("ours, 1 set", ("npr_1set",), True),
    ("ours, 2 sets", ("npr_2sets",), True),
    ("ours, 8 sets", ("npr_8sets",), True),
    ("CPU, 1 set", ("cpu_1set",), True),
    ("CPU, 2 sets", ("cpu_2sets",), True),
    ("CPU, 8 sets", ("cpu_8sets",), True),
    ("CPU interp., 1 set", ("cpu_interp_1set",), True),
    ("CPU interp., 2 sets", ("cpu_interp_2sets",), True),
    ("CPU interp., 8 sets", ("cpu_interp_8sets",), True),
    ("GL interp., 1 set", ("npr_interp_1set",), True),
    ("VTK GPU ray cast", ("vtk", "gpu"), False),
    ("VTK fixed-point", ("vtk", "fixed"), False),
)


def configurations(results: dict) -> list[tuple[str, dict, bool]]:
    """(label, timing record, ours?) of each configuration that was measured."""
    out = []
    for label, keys, ours in CONFIGS:
        rec: Any = results
        for k in keys:
            rec = rec.get(k) if isinstance(rec, dict) else None
        if isinstance(rec, dict) and "median_s" in rec:
            out.append((label, rec, ours))
    return out


def plot(results: dict, out_dir: Path) -> list[Path]:
    """Bar chart of the median frame time with min-max bars (and each frame as a dot)."""
    plt = pyplot()
    configs = configurations(results)
    fig, ax = plt.subplots(figsize=(9, 4))
    xs = np.arange(len(configs))
    med = [rec["median_s"] for _, rec, _ in configs]
    lo = [rec["median_s"] - rec.get("min_s", rec["median_s"]) for _, rec, _ in configs]
    hi = [rec.get("max_s", rec["median_s"]) - rec["median_s"] for _, rec, _ in configs]
    colours = ["tab:blue" if ours else "tab:gray" for _, _, ours in configs]
    ax.bar(xs, med, yerr=[lo, hi], capsize=5, color=colours)
    for x, (_, rec, _) in zip(xs, configs, strict=True):
        frames = rec.get("frame_s", [])
        ax.plot(np.full(len(frames), x + 0.25), frames, "k.", markersize=3)
    ax.set_xticks(xs, [label for label, _, _ in configs], fontsize=7, rotation=30, ha="right")
    ax.set_ylabel("seconds per frame (median, min-max; dots: frames)", fontsize=8)
    vtk = results.get("vtk", {})
    tail = f", VTK {vtk['version']}" if vtk.get("available") else ", VTK not available"
    ax.set_title(
        f"one brick: {results['volume']} {results['brick']}^3 at {results['size']}^2, "
        f"llvmpipe{tail}",
        fontsize=9,
    )
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "render.png"
    save_figure(fig, path)
    return [path]
