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
  8 sets <= 4x 1 set) are judged on it;
- ``palette_modes``: the one-set frame with palettes in uniform buffers,
  a float texture and a storage buffer;
- ``palettes_8sets_ms``: building the palettes of an 8-set style;
- ``vtk_gpu`` / ``vtk_fixed``: the same brick texels, image size, colour and
  opacity transfer function, shading on, through VTK's
  vtkGPUVolumeRayCastMapper (EGL, offscreen, on the same llvmpipe) and
  vtkFixedPointVolumeRayCastMapper, when ``vtk`` is importable (the optional
  ``peer`` extra).
"""

from __future__ import annotations

import math
import os
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from cluster.bench.report import Headline, pyplot, save_figure

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
BAR_VS_VTK_GPU = 1.0
BAR_VS_VTK_FIXED = 1.0
BAR_TWO_SETS = 1.3
BAR_EIGHT_SETS = 4.0
SET_COUNTS = (("1set", "one"), ("2sets", "two"), ("8sets", "eight"))


def _orbit(frames: int, size: int, radius: float = 3.0) -> list[Any]:
    from cluster.style import View

    views = []
    for i in range(frames):
        a = 2.0 * math.pi * i / frames
        eye = [radius * math.sin(a), 0.6, radius * math.cos(a)]
        views.append(View.from_dict({"eye": eye, "size": [size, size], "ortho_height": 1.3}))
    return views


def _styles(meta: Any) -> dict[str, Any]:
    from cluster.style import Style, presets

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
    base = {"depth_cue": {"enabled": True}, "sets": [full]}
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
    return {
        "one": Style.from_dict(base),
        "two": Style.from_dict(dict(base, sets=[full, second])),
        "eight": Style.from_dict(eight),
    }


def _time_npr(renderer: Any, style: Any, views: list[Any], meta: Any) -> dict[str, float]:
    from cluster.style import Camera, build_palettes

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
    from cluster.style import Camera, build_palettes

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


class _VtkMapper:
    """One VTK volume mapper on the brick's texels, rendering our views one at a time."""

    def __init__(self, vtk: Any, img: Any, cls: Any, pal: Any, meta: Any, size: int) -> None:
        self.mapper = mapper = cls()
        mapper.SetInputData(img)
        mapper.SetAutoAdjustSampleDistances(0)
        mapper.SetSampleDistance(float(pal.ds))
        prop = vtk.vtkVolumeProperty()
        ctf, otf = vtk.vtkColorTransferFunction(), vtk.vtkPiecewiseFunction()
        for i in range(256):  # the same TF, per index
            r, g, b, a = (float(v) for v in pal.tf[0, i])
            ctf.AddRGBPoint(i, r, g, b)
            otf.AddPoint(i, a)
        prop.SetColor(ctf)
        prop.SetScalarOpacity(otf)
        prop.SetScalarOpacityUnitDistance(float(meta.dref))
        prop.SetInterpolationTypeToLinear()
        prop.ShadeOn()
        prop.SetSpecular(0.4)
        prop.SetSpecularPower(24)
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        self.ren = ren = vtk.vtkRenderer()
        ren.AddVolume(volume)
        ren.SetBackground(1, 1, 1)
        self.win = win = vtk.vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.AddRenderer(ren)
        win.SetSize(size, size)
        ren.GetActiveCamera().ParallelProjectionOn()

    def render(self, v: Any) -> float:
        """Wall seconds of one frame of view ``v``."""
        cam = self.ren.GetActiveCamera()
        cam.SetPosition(*v.eye)
        cam.SetFocalPoint(*v.center)
        cam.SetViewUp(*v.up)
        cam.SetParallelScale(v.ortho_height / 2)
        self.ren.ResetCameraClippingRange()
        t = time.perf_counter()
        self.win.Render()
        return time.perf_counter() - t

    def close(self) -> str:
        name = type(self.win).__name__
        self.win.Finalize()
        return name


def _vtk_session(
    brick: Any, meta: Any, style: Any, views: list[Any], size: int, threads: int | None = None
) -> tuple[dict[str, Any], dict[str, _VtkMapper]]:
    """VTK's two mappers on the same texels (``{}`` and the reason when VTK is missing);
    the fixed-point one gets ``threads`` threads (those of our CPU backend) when given.
    Each has rendered one frame (the first uploads the volume)."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import vtk
        from vtk.util import numpy_support
    except ImportError as exc:
        return {"available": False, "reason": str(exc)}, {}
    if threads:
        vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(int(threads))
    from cluster.style import Camera, build_palettes

    pal = build_palettes(style, views[0], meta, Camera.from_view(views[0]))
    img = vtk.vtkImageData()
    nz, ny, nx = brick.scalar.shape
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*map(float, brick.step_xyz))
    img.SetOrigin(*map(float, brick.origin_xyz))
    arr = numpy_support.numpy_to_vtk(
        np.ascontiguousarray(brick.scalar).ravel(), deep=True, array_type=vtk.VTK_UNSIGNED_CHAR
    )
    img.GetPointData().SetScalars(arr)
    info: dict[str, Any] = {
        "available": True,
        "version": vtk.vtkVersion.GetVTKVersion(),
        "threads": vtk.vtkMultiThreader.GetGlobalMaximumNumberOfThreads() or "(all cores)",
    }
    mappers = {
        "gpu": _VtkMapper(vtk, img, vtk.vtkGPUVolumeRayCastMapper, pal, meta, size),
        "fixed": _VtkMapper(vtk, img, vtk.vtkFixedPointVolumeRayCastMapper, pal, meta, size),
    }
    for m in mappers.values():
        m.render(views[0])
    return info, mappers


def run(quick: bool = False, frames: int = 10, size: int = 512) -> dict:
    """Time the NPR renderer (and VTK's mappers when present) on one brick."""
    from cluster.node import BrickRenderer, choose_backend, create_context
    from cluster.node.backend import numba_available
    from cluster.node.context import describe
    from cluster.style import build_palettes
    from cluster.volume import open_prepared, resolve

    source = DATA / "bunny_ct.h5"
    if quick or not source.is_file():
        volume, brick_n = "builtin:phantom@96", 96
        frames, size = min(frames, 4), min(size, 256)
    else:
        volume, brick_n = str(source), 256
    path = resolve(volume, 1, brick_n, progress=False)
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
                from cluster.node.cpu import CpuBrickRenderer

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
    # Then without GL (with VTK's EGL windows open, moderngl's frames came out
    # empty): the CPU backend's 1, 2 and 8 sets and VTK's fixed-point mapper
    # take turns view by view, so the bars compare frames made under the same
    # load (this machine's speed drifts by up to 20 % over minutes).
    results["vtk"], vtk_mappers = _vtk_session(
        brick, meta, styles["one"], views, size, results.get("cpu_threads")
    )
    with ExitStack() as stack:
        jobs = {}
        if "cpu_threads" in results:
            from cluster.node.cpu import CpuBrickRenderer

            results["cpu_beside_gl"] = {s: results.pop(f"cpu_{s}") for s, _ in SET_COUNTS}
            # A renderer per style, so each keeps its style's occupancy (as a
            # served style does) instead of rebuilding it every frame.
            for suffix, key in SET_COUNTS:
                cpu = stack.enter_context(CpuBrickRenderer(brick, meta))
                _time_npr(cpu, styles[key], views[:1], meta)  # warm-up: occupancy
                jobs[f"cpu_{suffix}"] = (cpu, styles[key])
        peers = {"vtk_fixed": vtk_mappers["fixed"].render} if vtk_mappers else {}
        timed = _time_in_turn(jobs, views, meta, peers)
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


def _range(rec: dict) -> str:
    """``min-max s over N frames`` of one timing record."""
    if "max_s" not in rec:  # saved before max was kept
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
        # Beside GL: the frames timed in turn with GL's (older results have none).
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


#: The configurations of the plot: (label, path in the results, ours?).
CONFIGS = (
    ("ours, 1 set", ("npr_1set",), True),
    ("ours, 2 sets", ("npr_2sets",), True),
    ("ours, 8 sets", ("npr_8sets",), True),
    ("CPU, 1 set", ("cpu_1set",), True),
    ("CPU, 2 sets", ("cpu_2sets",), True),
    ("CPU, 8 sets", ("cpu_8sets",), True),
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
    fig, ax = plt.subplots(figsize=(6.5, 4))
    xs = np.arange(len(configs))
    med = [rec["median_s"] for _, rec, _ in configs]
    lo = [rec["median_s"] - rec.get("min_s", rec["median_s"]) for _, rec, _ in configs]
    hi = [rec.get("max_s", rec["median_s"]) - rec["median_s"] for _, rec, _ in configs]
    colours = ["tab:blue" if ours else "tab:gray" for _, _, ours in configs]
    ax.bar(xs, med, yerr=[lo, hi], capsize=5, color=colours)
    for x, (_, rec, _) in zip(xs, configs, strict=True):
        frames = rec.get("frame_s", [])
        ax.plot(np.full(len(frames), x + 0.25), frames, "k.", markersize=3)
    ax.set_xticks(xs, [label for label, _, _ in configs], fontsize=8)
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
