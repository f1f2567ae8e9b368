"""Renderer benchmark: one 256^3 brick of bunny_ct at 512 x 512 on llvmpipe.

Figures (over an orbit of ``frames`` views, seconds per frame, wall and
process CPU): every configuration keeps each frame's wall time
(``frame_s``) beside its median, min and max (``median_s``, ``min_s``,
``max_s``); ``plot()`` draws the medians with min-max bars, ours beside VTK's.

- ``npr_1set``: one set with every feature on (tone, silhouette, specular,
  gradient factors, position fade, depth cue), both passes, GL;
- ``npr_2sets``: the same plus a second, translucent set; ``npr_8sets``: eight
  copies of the first set;
- ``cpu_1set``, ``cpu_2sets``, ``cpu_8sets``: the same frames through the numba
  CPU backend (``cluster.node.cpu``, ``cpu_threads`` threads: the llvmpipe
  thread count), the three and VTK's fixed-point mapper taking turns view by
  view once GL is gone; ``cpu_beside_gl``: the same, timed view by view
  beside GL. ``backend`` is what ``create_renderer(backend="auto")`` picks
  here, and the three bars (1 set <= VTK fixed-point, 2 sets <= 1.3x 1 set,
  8 sets <= 4x 1 set) are judged on it. These are the ``corners``
  classification (docs/contract.md#classification);
- ``cpu_interp_1set``, ``cpu_interp_2sets``, ``cpu_interp_8sets``: the same
  styles with the ``interpolated`` classification, in the same turns (bars:
  1 set <= 0.6x VTK fixed-point, 2 sets <= 1.3x, 8 sets <= 3x its 1 set);
  ``npr_interp_1set``: GL's interpolated frame beside GL's corners frames;
- ``palette_modes``: the one-set frame with palettes in uniform buffers,
  a float texture and a storage buffer;
- ``palettes_8sets_ms``: building the palettes of an 8-set style;
- ``vtk_gpu`` / ``vtk_fixed``: the same brick texels, image size, colour and
  opacity transfer function, shading on, through VTK's
  vtkGPUVolumeRayCastMapper (EGL, offscreen, on the same llvmpipe) and
  vtkFixedPointVolumeRayCastMapper, when ``vtk`` is importable (the optional
  ``peer`` extra; :mod:`cluster.bench.vtk_peer`).

:mod:`cluster.bench.render_report` turns the figures into headline rows
and the bar chart.
"""

from __future__ import annotations

import math
import os
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench import DATA, render_styles
from cluster.bench.render_report import headlines, plot
from cluster.bench.vtk_peer import vtk_session
from cluster.node import BrickRenderer, choose_backend, create_context
from cluster.node.backend import numba_available
from cluster.node.cpu import CpuBrickRenderer
from cluster.node.gl.context import describe
from cluster.style import Camera, Style, View, build_palettes, presets
from cluster.style.halo import frame_with_halo
from cluster.volume import open_prepared, resolve

#: The suite's entry points (``npr-cluster bench render``).
__all__ = ["headlines", "plot", "run"]

SET_COUNTS = (("1set", "one"), ("2sets", "two"), ("8sets", "eight"))


def _orbit(frames: int, size: int, radius: float = 3.0) -> list[Any]:
    views = []
    for i in range(frames):
        a = 2.0 * math.pi * i / frames
        eye = [radius * math.sin(a), 0.6, radius * math.cos(a)]
        views.append(View.from_dict({"eye": eye, "size": [size, size], "ortho_height": 1.3}))
    return views


def _base_doc(meta: Any) -> dict[str, Any]:
    """The one-set document with every feature on (without a classification)."""
    doc = presets.document("tone-silhouette", meta)
    full = dict(doc["sets"][0])
    full["specular"] = {"enabled": True, "strength": 0.4, "shininess": 24}
    full["gradient"] = {
        "tone": [[0, 0.6], [0.3, 1], [1, 1]],
        "outline": [[0, 0], [0.15, 1], [1, 1]],
    }
    full["position"] = {
        "enabled": True,
        "space": "object",
        "axis": [0, 1, 0],
        "points": [[0, 1, 1, 1, 0.5], [1, 1, 1, 1, 1]],
    }
    return {"depth_cue": {"enabled": True}, "sets": [full]}


def _styles(meta: Any) -> dict[str, Any]:
    base = _base_doc(meta)
    full = base["sets"][0]
    pts = [p for p in full["transfer"]["points"]]
    lo = float(pts[0][0])
    # A faint set below the shell threshold (the inside of the bunny and its table).
    second = dict(full, name="faint", position={"enabled": False})
    second["transfer"] = {
        "space": full["transfer"].get("space", "value"),
        "points": [
            [lo * 0.3, 0.3, 0.4, 0.9, 0.0],
            [lo * 0.6, 0.3, 0.4, 0.9, 0.03],
            [lo * 0.9, 0.3, 0.4, 0.9, 0.0],
        ],
    }
    eight = dict(base, sets=[dict(full, name=f"s{i}") for i in range(8)])
    docs = {"one": base, "two": dict(base, sets=[full, second]), "eight": eight}
    styles = {}
    for key, doc in docs.items():
        styles[key] = Style.from_dict(dict(doc, classification="corners"))
        styles[f"{key}_interp"] = Style.from_dict(dict(doc, classification="interpolated"))
    return styles


def _time_npr(renderer: Any, style: Any, views: list[Any], meta: Any) -> dict[str, float]:
    walls, cpus = [], []
    for v in views:
        cam = Camera.from_view(v)
        t, c = time.perf_counter(), time.process_time()
        renderer.render(build_palettes(style, v, meta, cam), cam)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return _summary(walls, cpus)


def _time_in_turn(
    jobs: dict[str, tuple[Any, Any]],
    views: list[Any],
    meta: Any,
    peers: dict[str, Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """Every view's frame time of each job (a renderer and the style it renders)
    and each peer (a callable timing one view); all take turns view by view, so
    load from elsewhere falls on them alike."""
    peers = peers or {}
    walls: dict[str, list[float]] = {k: [] for k in [*jobs, *peers]}
    cpus: dict[str, list[float]] = {k: [] for k in jobs}
    for v in views:
        cam = Camera.from_view(v)
        for name, peer in peers.items():
            walls[name].append(peer(v))
        for name, (r, style) in jobs.items():
            t, c = time.perf_counter(), time.process_time()
            r.render(build_palettes(style, v, meta, cam), cam)
            walls[name].append(time.perf_counter() - t)
            cpus[name].append(time.process_time() - c)
    out = {k: _summary(walls[k], cpus[k]) for k in jobs}
    out.update({k: _summary(walls[k]) for k in peers})
    return out


def halo_ms(cpu: Any, style: Style, views: list[Any], meta: Any, repeats: int = 20) -> float:
    """Median milliseconds of the halo pass (cluster.style.halo) on a composited frame.

    The frame (the style with the halo on, RGBA and depth) is rendered once on
    the CPU backend; the pass is what the host runs after the gather, on the
    whole frame, whatever the worker count.
    """
    style = style.patch({"halo": {"enabled": True}})
    view = views[0]
    cam = Camera.from_view(view)
    image = cpu.render(build_palettes(style, view, meta, cam), cam)
    rgba, depth = image.to_full(), image.depth_full()
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame_with_halo(rgba, depth, style, meta.radius, view.width)
        t.append(time.perf_counter() - t0)
    return float(np.median(t) * 1e3)


def _time_features(stack: ExitStack, brick: Any, meta: Any, views: list[Any]) -> dict[str, Any]:
    """Each style feature's CPU frame beside the base frame, in turns
    (:mod:`cluster.bench.render_styles`), in the default classification."""
    styles = render_styles.styles(_base_doc(meta), meta, Style().classification)
    jobs = {}
    for key, style in styles.items():
        cpu = stack.enter_context(CpuBrickRenderer(brick, meta))
        _time_npr(cpu, style, views[:1], meta)  # warm-up: compile, occupancy
        jobs[key] = (cpu, style)
    timed = _time_in_turn(jobs, views, meta)
    return {"classification": Style().classification, **render_styles.ratios(timed)}


def _summary(walls: list[float], cpus: list[float] | None = None) -> dict[str, Any]:
    """Every frame's wall time (and CPU time) with their median and min-max."""
    out: dict[str, Any] = {
        "frame_s": [float(w) for w in walls],
        "median_s": float(np.median(walls)),
        "min_s": float(np.min(walls)),
        "max_s": float(np.max(walls)),
        "frames": len(walls),
    }
    if cpus is not None:
        out["cpu_s"] = [float(c) for c in cpus]
        out["median_cpu_s"] = float(np.median(cpus))
    return out


def run(quick: bool = False, frames: int = 10, size: int = 512) -> dict:
    """Time the NPR renderer (and VTK's mappers when present) on one brick."""
    source = DATA / "bunny_ct.h5"
    if quick or not source.is_file():
        volume, brick_n = "builtin:phantom@96", 96
        frames, size = min(frames, 4), min(size, 256)
    else:
        volume, brick_n = str(source), 256
    path = resolve(volume, 1, brick_n, progress=False, curvature=True)  # (contours' entry)
    with open_prepared(path) as pf:
        meta, brick = pf.meta, pf.brick(0)
    styles = _styles(meta)
    views = _orbit(frames, size)
    results: dict[str, Any] = {
        "volume": Path(volume).name,
        "brick": brick_n,
        "size": size,
        "lp_num_threads": os.environ.get("LP_NUM_THREADS", "(llvmpipe default)"),
    }
    ctx = create_context()
    try:
        results["gl"] = describe(ctx)
        have_numba = numba_available()
        results["backend"] = choose_backend("auto", ctx.info.get("GL_RENDERER"), have_numba)
        with ExitStack() as stack:
            rs: dict[str, Any] = {"npr": stack.enter_context(BrickRenderer(brick, meta, ctx))}
            if have_numba:
                t0 = time.perf_counter()
                rs["cpu"] = stack.enter_context(CpuBrickRenderer(brick, meta))
                results["cpu_setup_s"] = time.perf_counter() - t0
                results["cpu_threads"] = rs["cpu"].threads
            for suffix, key in SET_COUNTS:
                for r in rs.values():  # warm-up: compile, first upload, occupancy
                    _time_npr(r, styles[key], views[:1], meta)
                jobs: dict[str, tuple[Any, Any]] = {n: (r, styles[key]) for n, r in rs.items()}
                for name, rec in _time_in_turn(jobs, views, meta).items():
                    results[f"{name}_{suffix}"] = rec
            gl_interp = stack.enter_context(BrickRenderer(brick, meta, ctx))
            _time_npr(gl_interp, styles["one_interp"], views[:1], meta)
            pair = {
                "npr": (rs["npr"], styles["one"]),
                "npr_interp": (gl_interp, styles["one_interp"]),
            }
            timed_gl = _time_in_turn(pair, views, meta)
            results["npr_interp_1set"] = timed_gl["npr_interp"]
            results["voxel_bytes_uploaded"] = rs["npr"].stats["voxel_bytes_uploaded"]
            results["last_frame_bytes"] = rs["npr"].stats["last_frame_bytes"]
        modes = {}
        for mode in ("ubo", "texture", "ssbo"):
            with BrickRenderer(brick, meta, ctx, palette_mode=mode) as r:
                _time_npr(r, styles["one"], views[:1], meta)
                modes[mode] = _time_npr(r, styles["one"], views[: max(2, frames // 3)], meta)
        results["palette_modes"] = modes
    finally:
        ctx.release()
    t = []
    for v in views[:5] * 4:
        t0 = time.perf_counter()
        build_palettes(styles["eight"], v, meta)
        t.append(time.perf_counter() - t0)
    results["palettes_8sets_ms"] = float(np.median(t) * 1e3)
    # Then without GL (with VTK's EGL windows open, moderngl's frames come out
    # empty): the CPU backend's 1, 2 and 8 sets and VTK's fixed-point mapper
    # take turns view by view, so the bars compare frames made under the same
    # load (a shared machine's speed drifts by up to 20 % over minutes).
    results["vtk"], vtk_mappers = vtk_session(
        brick, meta, styles["one"], views, size, results.get("cpu_threads")
    )
    with ExitStack() as stack:
        jobs = {}
        if "cpu_threads" in results:
            results["cpu_beside_gl"] = {s: results.pop(f"cpu_{s}") for s, _ in SET_COUNTS}
            # A renderer per style, so each keeps its style's occupancy (as a
            # served style does) instead of rebuilding it every frame.
            for suffix, key in SET_COUNTS:
                for tag, style_key in (("cpu", key), ("cpu_interp", f"{key}_interp")):
                    cpu = stack.enter_context(CpuBrickRenderer(brick, meta))
                    _time_npr(cpu, styles[style_key], views[:1], meta)  # warm-up: occupancy
                    jobs[f"{tag}_{suffix}"] = (cpu, styles[style_key])
        peers = {"vtk_fixed": vtk_mappers["fixed"].render} if vtk_mappers else {}
        timed = _time_in_turn(jobs, views, meta, peers)
        if "cpu_threads" in results:
            results["styles"] = _time_features(stack, brick, meta, views)
            results["halo_ms"] = halo_ms(jobs["cpu_1set"][0], styles["one"], views, meta)
    if "vtk_fixed" in timed:
        results["vtk"]["fixed"] = timed.pop("vtk_fixed")
    results.update(timed)
    if vtk_mappers:
        gpu = vtk_mappers["gpu"]
        results["vtk"]["gpu"] = _summary([gpu.render(v) for v in views])
        results["vtk"]["window"] = gpu.close()
        vtk_mappers["fixed"].close()
    gpu = results["vtk"].get("gpu")
    if gpu:
        fixed = results["vtk"]["fixed"]["median_s"]
        results["ratio_vs_vtk_gpu"] = results["npr_1set"]["median_s"] / gpu["median_s"]
        results["ratio_vs_vtk_fixed"] = results["npr_1set"]["median_s"] / fixed
        if "cpu_1set" in results:
            results["ratio_cpu_vs_vtk_fixed"] = results["cpu_1set"]["median_s"] / fixed
    return results
