"""The numba CPU brick renderer against the numpy reference, closed forms and itself.

Every case of the GL-vs-reference tests (test_node_render.py's CASES and
SIDES, the 3-way split, test_node_random.py's 24 random styles and views) is
run through :class:`cluster.node.cpu.CpuBrickRenderer` with the same
tolerance, plus jittered lattices (``seed``) and clip planes
(``camera.clip``) against closed forms and the reference, split == unsplit
with both, and the backend choice. (The clip, jitter and seam modules run
again with this backend through testkit/stand_in.py.) The kernel compiles once
per machine (numba's cache, ~12 s of CPU); later runs load it.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
from test_node_random import random_case
from test_node_render import ALL, CASES, SIDES, TOL, one_set, style, uniform_prep, view

from cluster.reference import render_brick
from cluster.style import Camera, build_palettes
from cluster.style.sampling import jitter, jitter_image
from testkit.scenes import (
    SPLIT_EYES,
    assert_split_matches,
    blob_volume,
    prepared,
    save_diff,
)

pytestmark = pytest.mark.timeout(300)


def cpu(brick, meta, **kw):
    from cluster.node.cpu import CpuBrickRenderer

    return CpuBrickRenderer(brick, meta, **kw)


def render_cpu(brick, meta, st, vw, seed=0, clip=None, **kw):
    cam = Camera.from_view(vw)
    if clip is not None:
        cam = with_clip(cam, clip)
    pal = build_palettes(st, vw, meta, cam)
    with cpu(brick, meta, **kw) as r:
        return r.render(pal, cam, seed=seed).to_full()


@dataclasses.dataclass(frozen=True)
class ClipCamera(Camera):
    """A camera with clip planes ``[nx, ny, nz, d]`` (keep ``n . p <= d``)."""

    clip: np.ndarray | None = None


def with_clip(cam, planes):
    fields = {f.name: getattr(cam, f.name) for f in dataclasses.fields(cam) if f.name != "clip"}
    return ClipCamera(**fields, clip=np.asarray(planes, np.float64))


def check(prep, st, vw, name, artifacts, brick_index=0):
    brick = prep.bricks[brick_index]
    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, prep.meta, cam)
    want = render_brick(brick, prep.meta, pal, cam).to_full()
    got = render_cpu(brick, prep.meta, st, vw)
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"cpu_{name}", got, want)
    assert want[..., 3].max() > 0.2, "the case must show something"
    assert err <= TOL, f"{name}: max abs error {err:.4f} > {TOL:.4f}"


@pytest.fixture(scope="module")
def blob():
    return prepared(blob_volume(), workers=1, brick=16)


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_reference(blob, name, artifacts):
    st, vw = CASES[name]
    check(blob, st, vw, name, artifacts)


@pytest.mark.parametrize("side", sorted(SIDES))
def test_each_side_matches_reference(blob, side, artifacts):
    up = (0, 0, 1) if "y" in side else (0, 1, 0)
    vw = view(eye=SIDES[side], up=up, size=(32, 32))
    st = style([one_set(**ALL)], depth=True, sampling=1.0)
    check(blob, st, vw, f"side{side}", artifacts)


def test_split_brick_of_a_real_split_matches_reference(artifacts):
    prep = prepared(blob_volume(), workers=3, brick=16)
    st = style([one_set(**ALL)], depth=True)
    vw = view(eye=(1.1, 0.8, 2.0), projection="perspective")
    for i in range(3):
        check(prep, st, vw, f"split3_{i}", artifacts, brick_index=i)


@pytest.mark.parametrize("seed", range(24))
def test_random_styles_match_reference(blob, seed, artifacts):
    st, vw = random_case(seed)
    check(blob, st, vw, f"random_{seed}", artifacts)


def test_jitter_hash_is_the_sampling_module_s():
    from cluster.node.cpu.kernels import _jitter

    rng = np.random.default_rng(5)
    px = rng.integers(0, 70000, 200)
    py = rng.integers(0, 70000, 200)
    for seed in (0, 1, 2, 7, 1000):
        want = jitter(px, py, seed)
        got = np.array([_jitter(int(x), int(y), seed) for x, y in zip(px, py, strict=True)])
        np.testing.assert_array_equal(got, want)


def _slab_alpha(a: float, ds: float, dref: float, half: float, j: np.ndarray) -> np.ndarray:
    """Opacity through a uniform slab [-half, half] on planes (n + j) ds."""
    n = np.arange(-1000, 1001)[:, None]
    count = np.sum(np.abs((n + j[None, :]) * ds) <= half, axis=0)
    return 1 - (1 - a) ** (count * ds / dref)


def test_jittered_lattice_follows_each_pixel_s_offset():
    """Uniform slab seen along z: each pixel's sample count is that of its own offset."""
    prep = uniform_prep((10, 12, 16))
    a = 0.08
    st = style(
        [one_set(transfer={"space": "index", "points": [[0, 1, 1, 1, a], [255, 1, 1, 1, a]]})]
    )
    vw = view(eye=(0, 0, 3), size=(24, 24))
    ds = 0.9 * prep.meta.dref
    half = prep.meta.world_size_xyz[2] / 2
    plain = render_cpu(prep.bricks[0], prep.meta, st, vw, seed=0)
    for seed in (1, 3):
        img = render_cpu(prep.bricks[0], prep.meta, st, vw, seed=seed)
        j = jitter_image(24, 24, seed)[8:16, 8:16].ravel()
        want = _slab_alpha(a, ds, prep.meta.dref, half, j)
        np.testing.assert_allclose(img[8:16, 8:16, 3].ravel(), want, atol=1e-4)
        assert np.abs(img - plain).max() > 1e-3, "a seed must move the lattice"


def test_clip_planes_keep_the_samples_behind_them():
    prep = uniform_prep((10, 12, 16))
    a = 0.08
    st = style(
        [one_set(transfer={"space": "index", "points": [[0, 1, 1, 1, a], [255, 1, 1, 1, a]]})]
    )
    vw = view(eye=(0, 0, 3), size=(24, 24))
    brick, meta = prep.bricks[0], prep.meta
    full = render_cpu(brick, meta, st, vw)
    # x <= 0: the right half of the image is gone, the left half untouched.
    img = render_cpu(brick, meta, st, vw, clip=[[1, 0, 0, 0]])
    assert img[:, 13:, 3].max() == 0.0
    np.testing.assert_array_equal(img[:, :11], full[:, :11])
    # z <= 0.05 (facing the eye): only the far part of the slab is sampled.
    ds = 0.9 * meta.dref
    half = meta.world_size_xyz[2] / 2
    img = render_cpu(brick, meta, st, vw, clip=[[0, 0, 1, 0.05]])
    n = np.arange(-1000, 1001)
    z = n * ds
    count = int(np.sum((np.abs(z) <= half) & (z <= 0.05)))
    assert img[12, 12, 3] == pytest.approx(1 - (1 - a) ** (count * ds / meta.dref), abs=1e-4)
    # Two planes whose kept half-spaces do not meet: nothing.
    img = render_cpu(brick, meta, st, vw, clip=[[1, 0, 0, -0.1], [-1, 0, 0, -0.1]])
    assert img[..., 3].max() == 0.0


@pytest.mark.parametrize(
    "seed, clip", [(0, None), (2, None), (0, [[0.3, 1.0, 0.2, 0.05]]), (5, [[-1, 0.2, 0, 0.1]])]
)
def test_split_bricks_composite_to_the_unsplit_render(seed, clip, artifacts):
    """Two bricks cut from one brick's texels composite exactly, jitter and clips included."""
    prep = prepared(blob_volume((14, 14, 14)), workers=1, brick=18)
    whole = prep.bricks[0]
    st = style([one_set(**ALL)], depth=True, sampling=0.75)
    for i, eye in enumerate(SPLIT_EYES):
        for projection in ("orthographic", "perspective"):
            vw = view(eye=eye, size=(40, 40), projection=projection)
            cam = Camera.from_view(vw)
            if clip is not None:
                cam = with_clip(cam, clip)
            pal = build_palettes(st, vw, prep.meta, cam)
            assert_split_matches(
                lambda b: cpu(b, prep.meta),
                whole,
                pal,
                cam,
                artifacts,
                f"cpu_split_{i}_{projection}_{seed}",
                seed=seed,
            )


def test_jitter_and_clip_match_the_reference(blob, artifacts):
    """Against the reference's own jitter and clip planes."""
    st = style([one_set(**ALL)], depth=True)
    vw = view(eye=(0.7, -0.4, 2.5))
    cam = with_clip(Camera.from_view(vw), [[0.2, 1.0, 0.1, 0.05]])
    pal = build_palettes(st, vw, blob.meta, cam)
    want = render_brick(blob.bricks[0], blob.meta, pal, cam, seed=3).to_full()
    with cpu(blob.bricks[0], blob.meta) as r:
        got = r.render(pal, cam, seed=3).to_full()
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, "cpu_jitter_clip", got, want)
    assert err <= TOL


def test_skip_block_size_and_thread_count_do_not_change_the_image(blob):
    st = style([one_set(**ALL)], depth=True)
    vw = view(eye=(0.7, -0.4, 2.5))
    images = [render_cpu(blob.bricks[0], blob.meta, st, vw, block=b) for b in (2, 4, 8)]
    images.append(render_cpu(blob.bricks[0], blob.meta, st, vw, threads=1))
    for img in images[1:]:
        np.testing.assert_allclose(img, images[0], atol=1e-5)


def _no_depth_bounds(depth, boxes, geo, ipar):
    depth[..., 0] = -1e300
    depth[..., 1] = 1e300


INSIDE_EYES = [(0.1, 0.05, 0.2), (-0.3, 0.2, -0.1)]


@pytest.mark.parametrize("seed", range(0, 24, 3))
def test_occupied_depth_range_changes_no_sample(blob, seed, monkeypatch):
    """Starting and ending each ray at its pixel's occupied depth range (and the
    super-block boxes behind it) keeps exactly the samples of a walk of the
    whole box: the same image to the bit, orthographic, perspective, an eye
    inside the volume, whole and split bricks."""
    from cluster.node.cpu import kernels

    st, vw = random_case(seed)
    cases = [(blob, 0, vw)]
    if seed % 2 == 0:
        eye = INSIDE_EYES[seed % 4 // 2]
        cases.append((blob, 0, view(eye=eye, projection="perspective", fov_y=70.0)))
    split = prepared(blob_volume(), workers=3, brick=16)
    cases += [(split, i, vw) for i in range(3)]
    bounded = [render_cpu(p.bricks[i], p.meta, st, v) for p, i, v in cases]
    monkeypatch.setattr(kernels, "depth_bounds", _no_depth_bounds)
    for (p, i, v), want in zip(cases, bounded, strict=True):
        got = render_cpu(p.bricks[i], p.meta, st, v)
        assert np.array_equal(got, want), f"brick {i} of {len(p.bricks)}, view {v.eye}"
    assert any(img[..., 3].max() > 0.2 for img in bounded), "the cases must show something"


def _owned_samples(lo, hi, o, d, ds=0.01):
    """(samples the kernel reads, samples the exact per-sample test owns) of one
    ray through an empty-free 9^3 grid over the owned box [lo, hi)."""
    from cluster.node.cpu import layout as K
    from cluster.node.cpu.ray import shade_ray

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    step = (hi - lo) / 8
    geo = np.zeros(K.N_GEO)
    ip = np.zeros(K.N_IPAR, np.int64)
    for off, value in (
        (K.G_ORIGIN, lo), (K.G_STEP, step), (K.G_INV_STEP, 1 / step),
        (K.G_OWN_LO, lo), (K.G_OWN_HI, hi), (K.G_WALK_LO, lo), (K.G_WALK_HI, hi), (K.G_FWD, d),
    ):  # fmt: skip
        geo[off : off + 3] = value
    geo[K.G_DS], geo[K.G_CORR], geo[K.G_RADIUS], geo[K.G_STOP] = ds, 1.0, 1.0, 0.999
    ip[K.I_DIM : K.I_DIM + 3], ip[K.I_NB : K.I_NB + 3] = 9, 3
    ip[K.I_SHIFT], ip[K.I_THREADS] = 2, 1
    counts = shade_ray(
        np.zeros((1, 1, 4), np.float32), 0, 0, *o, *d, 0.0, -1e300, 1e300,
        np.zeros(9**3, np.uint32), np.zeros(27, np.uint8), np.zeros((1, 256, K.COLS), np.float32),
        np.zeros((1, 256, K.POS_COLS), np.float32), np.zeros(256, np.uint8),
        np.zeros((1, K.N_SETV)), geo, ip, np.zeros((0, 4)), np.zeros(0, np.float32),
    )  # fmt: skip
    of, df = float(np.dot(o, d)), float(np.dot(d, d))
    exact = 0
    for n in range(-1000, 1000):
        t = ((n + 0.0) * ds - of) / df
        p = [o[i] + t * d[i] for i in range(3)]
        exact += all(lo[i] <= p[i] < hi[i] for i in range(3))
    return counts[2], exact


def test_a_ray_nearly_in_a_shared_face_is_drawn_by_exactly_one_brick():
    """A ray 4 float steps from the face x = 0.25 between two bricks, moving 6e-17
    along x per unit (a view along z with trigonometry's rounding in it): its
    computed positions cross the face far from where the exact ray does. Each
    brick keeps exactly the samples its per-sample test owns, so the two
    together keep every sample once (the walk box and the owned-interval fast
    path both allow for that rounding)."""
    o = (0.25 - 4 * 2.0**-55, 0.1, -2.0)
    d = (6e-17, 0.0, 1.0)
    left = _owned_samples((-0.25, -1, -1), (0.25, 1, 1), o, d)
    right = _owned_samples((0.25, -1, -1), (0.75, 1, 1), o, d)
    assert left[0] == left[1] and right[0] == right[1], (left, right)
    assert left[1] + right[1] == 200  # z from -1 to 1 at ds = 0.01


def test_stats_release_and_empty_frames(blob):
    brick = blob.bricks[0]
    vw = view()
    cam = Camera.from_view(vw)
    st = style([one_set(**ALL)] * 2)
    with cpu(brick, blob.meta, threads=1) as r:
        assert r.stats["voxel_bytes_uploaded"] == brick.scalar.size * 4
        r.render(build_palettes(st, vw, blob.meta, cam), cam)
        s = r.stats
        assert s["frames"] == 1 and s["threads"] == 1
        assert s["last_frame_occupancy_bytes"] > 0
        assert s["last_readback_s"] == 0.0
        assert s["last_counts"]["shaded"] > 0
        r.render(build_palettes(st, vw, blob.meta, cam), cam)
        assert r.stats["last_frame_occupancy_bytes"] == 0  # same TFs: occupancy kept
        clear = style([one_set(transfer={"space": "index", "points": [[0, 1, 1, 1, 0]]})])
        img = r.render(build_palettes(clear, vw, blob.meta, cam), cam)
        assert img.is_empty and img.full_shape == (36, 40)
    r.release()
    r.release()
    with pytest.raises(RuntimeError):
        r.render(build_palettes(st, vw, blob.meta, cam), cam)
    with pytest.raises(ValueError, match="seed"):
        cpu(brick, blob.meta).render(build_palettes(st, vw, blob.meta, cam), cam, seed=-1)
    with pytest.raises(ValueError, match="threads"):
        cpu(brick, blob.meta, threads=0)


def test_default_threads_follow_the_environment(monkeypatch):
    from cluster.node.cpu import default_threads

    most = numba.config.NUMBA_NUM_THREADS
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.setenv("LP_NUM_THREADS", "1")
    assert default_threads() == 1
    monkeypatch.setenv("LP_NUM_THREADS", "999")
    assert default_threads() == most
    monkeypatch.delenv("LP_NUM_THREADS")
    assert default_threads() == most


def test_backend_choice():
    from cluster.node import RendererError, choose_backend

    llvmpipe = "llvmpipe (LLVM 15.0.6, 256 bits)"
    gpu = "NVIDIA H100 80GB HBM3/PCIe/SSE2"
    assert choose_backend("auto", llvmpipe, True) == "cpu"
    assert choose_backend("auto", "softpipe", True) == "cpu"
    assert choose_backend("auto", None, True) == "cpu"  # no GL at all
    assert choose_backend("auto", gpu, True) == "gl"
    assert choose_backend("auto", llvmpipe, False) == "gl"
    assert choose_backend("gl", llvmpipe, True) == "gl"
    assert choose_backend("cpu", gpu, True) == "cpu"
    with pytest.raises(RendererError, match="numba"):
        choose_backend("cpu", gpu, False)
    with pytest.raises(RendererError, match="OpenGL"):
        choose_backend("gl", None, True)
    with pytest.raises(RendererError, match="no brick renderer"):
        choose_backend("auto", None, False)
    with pytest.raises(ValueError, match="backend"):
        choose_backend("vulkan", gpu, True)


def test_the_commands_offer_the_same_backends():
    from cluster.commands import serve
    from cluster.node import BACKENDS

    assert tuple(serve.BACKENDS) == BACKENDS


@pytest.mark.gl
def test_create_renderer_picks_cpu_on_llvmpipe_and_gl_when_asked(blob, ctx):
    from cluster.node import BrickRenderer, create_renderer
    from cluster.node.cpu import CpuBrickRenderer

    soft = "llvmpipe" in ctx.info["GL_RENDERER"].lower()
    with create_renderer(blob.bricks[0], blob.meta, "auto", ctx) as r:
        assert isinstance(r, CpuBrickRenderer if soft else BrickRenderer)
    with create_renderer(blob.bricks[0], blob.meta, "gl", ctx) as r:
        assert isinstance(r, BrickRenderer)
    with create_renderer(blob.bricks[0], blob.meta, "cpu", threads=1) as r:
        assert isinstance(r, CpuBrickRenderer) and r.threads == 1
    with pytest.raises(ValueError, match="backend"):
        create_renderer(blob.bricks[0], blob.meta, "metal")


@pytest.mark.gl
def test_cpu_and_gl_agree(blob, ctx):
    """Both backends on the all-features three-set case, side by side."""
    from cluster.node import BrickRenderer

    st, vw = CASES["three_sets_all"]
    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, blob.meta, cam)
    with BrickRenderer(blob.bricks[0], blob.meta, ctx) as r:
        gl_img = r.render(pal, cam)
    with cpu(blob.bricks[0], blob.meta) as r:
        cpu_img = r.render(pal, cam)
    assert cpu_img.rect == gl_img.rect
    assert float(np.abs(cpu_img.to_full() - gl_img.to_full()).max()) <= TOL
