"""``npr-cluster info FILE [--json]``: describe an input volume, a time series or a prepared file.

The ``--json`` keys are documented in docs/format.md.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from cluster.commands.prep import add_source_arguments
from cluster.volume.bricksize import describe_bricks, resample_factors, resample_line, texels_zyx
from cluster.volume.codebook import codebook_errors
from cluster.volume.fileformat import is_prepared, open_prepared
from cluster.volume.quantize import value_range
from cluster.volume.readers import is_builtin, load
from cluster.volume.series import VolumeSeries, uniform_step
from cluster.volume.series_file import is_prepared_series, open_prepared_series
from cluster.volume.seriesreaders import open_series

NAME = "info"
HELP = "describe an input volume or a prepared brick file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "file",
        metavar="FILE",
        help="input volume or time series, builtin:phantom, builtin:series@N:T or prepared file",
    )
    add_source_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def describe(target: str, dataset: str | None = None, level: int | None = None) -> dict[str, Any]:
    """The ``info`` record of a file (see docs/format.md for the keys)."""
    from pathlib import Path

    if not is_builtin(target) and is_prepared(Path(target)):
        steps: dict[str, Any] = {}
        if is_prepared_series(target):
            with open_prepared_series(target) as ps:
                m = ps.meta
                steps = {
                    "steps": ps.steps,
                    "times": [float(t) for t in ps.times],
                    "sample_steps": [int(t) for t in ps.sample_steps],
                }
        else:
            with open_prepared(target) as pf:
                m = pf.meta
        mean_err, max_err = codebook_errors(np.asarray(m.directions))
        bricks = [
            {
                k: b[k]
                for k in (
                    "index",
                    "voxel_lo_zyx",
                    "voxel_hi_zyx",
                    "ghost_lo_zyx",
                    "ghost_hi_zyx",
                    "lo_xyz",
                    "hi_xyz",
                )
            }
            | {"texels_zyx": list(texels_zyx(m, b))}
            for b in m.bricks
        ]
        return {
            "kind": "prepared",
            "path": str(target),
            "format_version": m.format_version,
            "shape_zyx": list(m.shape_zyx),
            "dtype": m.dtype,
            "spacing_zyx": list(m.spacing_zyx),
            "value_range": list(m.value_range),
            "workers": m.workers,
            "brick": m.brick,
            "brick_request": m.brick_request or None,
            "memory_per_worker": m.memory_per_worker or None,
            "bricks_text": describe_bricks(m),
            "resampled_xyz": list(resample_factors(m)),
            "resampled": resample_line(m),
            "bricks": bricks,
            "tree": m.tree,
            "mse_lloyd_max": m.mse_lloyd_max,
            "mse_uniform": m.mse_uniform,
            "magnitude_scale": m.magnitude_scale,
            "histogram2d": m.histogram2d is not None,
            "pyramid_levels": int(m.pyramid),
            "codebook_size": int(len(m.directions)),
            "codebook_mean_error_deg": mean_err,
            "codebook_max_error_deg": max_err,
            "world_size_xyz": list(m.world_size_xyz),
            "dref": m.dref,
            "radius": m.radius,
            "scale": m.scale,
            "source": m.source,
            "dataset": m.dataset,
        } | steps
    series = open_series(target, dataset, level)
    if series is not None:
        return describe_series(series, str(target))
    vol = load(target, dataset=dataset, level=level)
    return {
        "kind": "input",
        "path": str(target),
        "shape_zyx": list(vol.shape_zyx),
        "dtype": str(vol.data.dtype.newbyteorder("=")),
        "spacing_zyx": list(vol.spacing_zyx),
        "value_range": list(value_range(vol.data)),
        "dataset": vol.dataset,
    }


def describe_series(series: VolumeSeries, path: str) -> dict[str, Any]:
    """The ``info`` record of a time series: its grid and times, read from metadata only."""
    times = [float(t) for t in series.times]
    return {
        "kind": "series",
        "path": path,
        "steps": series.steps,
        "times": times,
        "time_first": times[0],
        "time_last": times[-1],
        "time_step": uniform_step(series.times),
        "shape_zyx": list(series.shape_zyx),
        "dtype": str(series.dtype.newbyteorder("=")),
        "spacing_zyx": list(series.spacing_zyx),
        "dataset": series.dataset,
    }


def _series_text(rec: dict[str, Any]) -> str:
    if rec["steps"] == 1:
        times = f"{rec['time_first']:g} (one step)"
    elif rec["time_step"] is not None:
        times = (
            f"{rec['time_first']:g} .. {rec['time_last']:g} (uniform, step {rec['time_step']:g})"
        )
    else:
        times = f"{rec['time_first']:g} .. {rec['time_last']:g} (not uniform)"
    return "\n".join(
        [
            f"{rec['path']}: time series of {rec['steps']} steps",
            f"  steps             {rec['steps']}",
            f"  times             {times}",
            f"  shape (z, y, x)   {tuple(rec['shape_zyx'])} per step",
            f"  dtype             {rec['dtype']}",
            f"  spacing (z, y, x) {tuple(rec['spacing_zyx'])}",
        ]
    )


def _joint_text(rec: dict[str, Any]) -> str:
    if rec["histogram2d"]:
        every = " over every step" if "steps" in rec else ""
        return f"stored (256 scalar indices x 256 magnitude bytes{every})"
    if "steps" in rec:
        return "not stored (npr-cluster prep stores it)"
    return "not stored (serve counts it from the bricks; npr-cluster prep stores it)"


def _text(rec: dict[str, Any]) -> str:
    if rec["kind"] == "series":
        return _series_text(rec)
    what = f"time series of {rec['steps']} steps" if "steps" in rec else "volume"
    lines = [
        f"{rec['path']}: {rec['kind']} {what}",
        f"  shape (z, y, x)   {tuple(rec['shape_zyx'])}",
        f"  dtype             {rec['dtype']}",
        f"  spacing (z, y, x) {tuple(rec['spacing_zyx'])}",
        f"  value range       {rec['value_range'][0]:g} .. {rec['value_range'][1]:g}",
    ]
    if rec["kind"] == "prepared":
        lines += [
            f"  format version    {rec['format_version']}",
            f"  workers           {rec['workers']}",
        ]
        if "steps" in rec:
            lines += [
                f"  steps             {rec['steps']}, times {rec['times'][0]:g} .. "
                f"{rec['times'][-1]:g}",
                f"  tables from steps {rec['sample_steps']} (shared by every step)",
            ]
        lines += [
            f"  bricks            {rec['bricks_text']}",
            f"  MSE Lloyd-Max     {rec['mse_lloyd_max']:.6g}",
            f"  MSE uniform       {rec['mse_uniform']:.6g}",
            f"  codebook error    mean {rec['codebook_mean_error_deg']:.2f} deg, "
            f"max {rec['codebook_max_error_deg']:.2f} deg ({rec['codebook_size']} directions)",
            f"  magnitude scale   {rec['magnitude_scale']:.6g}",
            f"  2-D histogram     {_joint_text(rec)}",
        ]
        if rec.get("pyramid_levels"):
            n = rec["pyramid_levels"]
            lines.append(
                f"  pyramid           {n} coarser level{'' if n == 1 else 's'} "
                "(drafts sample them under serve --draft-levels)"
            )
        if rec["resampled"] is not None:
            lines.append(f"  {rec['resampled']}")
        lines.append("  bricks (voxel range z, y, x; [with ghosts]; texels z, y, x):")
        for b in rec["bricks"]:
            own = " ".join(
                f"{lo}:{hi}" for lo, hi in zip(b["voxel_lo_zyx"], b["voxel_hi_zyx"], strict=True)
            )
            gh = " ".join(
                f"{lo}:{hi}" for lo, hi in zip(b["ghost_lo_zyx"], b["ghost_hi_zyx"], strict=True)
            )
            tex = " ".join(str(t) for t in b["texels_zyx"])
            lines.append(f"    {b['index']:3d}  {own}  [{gh}]  {tex}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    rec = describe(args.file, args.dataset, args.level)
    print(json.dumps(rec) if args.json else _text(rec))
    return 0
