"""``BrickRenderer``: one brick's voxels on the GPU, one ray-cast draw per frame.

::

    Brick --(once)--> RGBA8 3-D texture (scalar, direction, magnitude)
                      + block min / max (``block`` texels a side, 4 by default)
          --(first interpolated frame)--> float16 3-D textures, linear filtering:
                      scalar; (m / 255) * normal and m
    Palettes --(per frame)--> float palette table + occupancy distance field (3-D texture)
    Camera --(per frame)--> uniforms --> draw the brick's screen rectangle
                                     --> RGBA32F read back --> SparseImage

The frame's set-up (occupancy, walk box, screen rectangle) and bookkeeping
are the shared core's (:class:`cluster.node.core.frames.BrickFrames`).
"""

from __future__ import annotations

import time
from typing import Any

import moderngl
import numpy as np

from cluster.compositing.sparse import SparseImage
from cluster.node.core.errors import RendererError
from cluster.node.core.frames import (
    SKIP_BLOCK,
    STOP_ALPHA,
    BrickFrames,
    check_block,
    clip_planes,
    frame_stats,
)
from cluster.node.gl import contours, depth, packing, shaders, spheres, transfer2d
from cluster.node.gl.context import create_context
from cluster.style.camera import Camera
from cluster.style.normals import MIN_NORMAL_LENGTH
from cluster.style.palettes import Palettes
from cluster.volume.types import Brick, VolumeMeta

MAX_CLIP = 6
"""Clip planes the shader takes (``MAX_CLIP`` in raycast.frag.glsl)."""

PALETTE_MODES = ("ubo", "texture", "ssbo")


class BrickRenderer(BrickFrames):
    """Renders one brick with the NPR model; voxels are uploaded once.

    Parameters
    ----------
    brick, meta
        A :class:`cluster.volume.Brick` and the volume's ``VolumeMeta``.
    ctx
        A moderngl context to share; ``None`` creates (and later releases) one.
    block
        Edge of the empty-space-skipping blocks, in texels
        (:data:`~cluster.node.core.frames.SKIP_BLOCK` by default).
    palette_mode
        Where palettes live: ``"ubo"`` (uniform buffers, the default and the
        fastest on llvmpipe), ``"texture"`` (a float 2-D texture) or
        ``"ssbo"``; all are kept so the benchmark can compare them.
    """

    def __init__(
        self,
        brick: Brick,
        meta: VolumeMeta,
        ctx: moderngl.Context | None = None,
        palette_mode: str = "ubo",
        block: int = SKIP_BLOCK,
    ) -> None:
        if palette_mode not in PALETTE_MODES:
            raise ValueError(f"palette_mode must be one of {PALETTE_MODES}, got {palette_mode!r}")
        check_block(block)
        self.block = block
        self._own_ctx = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self.palette_mode = palette_mode
        self._released = False
        self._objects: list[Any] = []
        self._target = depth.DepthTarget(self.ctx, with_depth=False)  # frames without
        self._pal_tex: Any = None
        self._pal_rows = 0
        self._ubos: list[moderngl.Buffer] = []
        self._interp_tex: tuple[moderngl.Texture3D, moderngl.Texture3D] | None = None
        self._spheres = spheres.SphereTexture(self.ctx)
        self._depth = depth.DepthTarget(self.ctx)  # frames with a halo (cluster.style.halo)
        self._tf2d = transfer2d.Tf2dTexture(self.ctx)
        self._contours = contours.ContourTextures(self.ctx)
        self.stats: dict[str, Any] = frame_stats()
        try:
            self._setup(brick, meta)
        except Exception:
            self.release()
            raise

    # -- setup ---------------------------------------------------------------

    def _setup(self, brick: Brick, meta: VolumeMeta) -> None:
        ctx = self.ctx
        # (sets, clip planes, interpolated, lit spheres, 2-D TF) -> (program, vao)
        self._programs: dict[tuple[int, int, bool, bool, bool, bool], tuple[Any, Any]] = {}
        quad = np.array([-1, -1, 1, -1, -1, 1, 1, 1], np.float32)
        self._vbo = ctx.buffer(quad.tobytes())
        self._objects.append(self._vbo)
        self._default_fbo = ctx.detect_framebuffer(0)

        self._setup_frames(brick, meta, self.block)
        bounds = self.bounds
        voxels = packing.pack_voxels(brick)
        nz, ny, nx = voxels.shape[:3]
        self._vox = ctx.texture3d((nx, ny, nz), 4, voxels.tobytes(), alignment=1, dtype="f1")
        self._vox.filter = (moderngl.NEAREST, moderngl.NEAREST)
        bz, by, bx = self.block_min.shape
        self._occ = ctx.texture3d((bx, by, bz), 1, None, alignment=1, dtype="f1")
        self._occ.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._objects += [self._vox, self._occ]
        self._count_upload(voxels.nbytes)
        # Kept for the interpolated classification's textures, made on first use
        # (and let go then).
        self._pending: tuple[Brick, np.ndarray] | None = (brick, np.asarray(meta.directions))
        self._contours.keep(brick)

        self._static = {
            "u_vox": 0,
            "u_occ": 1,
            "u_scal": 3,
            "u_grad": 4,
            "u_sphere": spheres.UNIT,
            "u_tf2d": transfer2d.UNIT,
            "u_texdim": (nx, ny, nz),
            "u_inv_texdim": (1.0 / nx, 1.0 / ny, 1.0 / nz),
            "u_nblocks": (bx, by, bz),
            "u_origin": tuple(bounds.origin),
            "u_step": tuple(bounds.step),
            "u_inv_step": tuple(1.0 / bounds.step),
            "u_own_lo": tuple(bounds.own_lo),
            "u_own_hi": tuple(bounds.own_hi),
            "u_hi_incl": tuple(bounds.outer_hi.astype(np.float64)),
            "u_stop_alpha": STOP_ALPHA,
            "u_block_shift": int(self.block).bit_length() - 1,
        }
        if self.palette_mode == "texture":
            self._static["u_pal"] = 2
        self._use_program(1)  # build the common one-set program now: fail early

    def _use_program(
        self,
        nsets: int,
        clip: int = 0,
        interpolated: bool = False,
        sphere: bool = False,
        tf2d: bool = False,
        contour: bool = False,
    ) -> None:
        """Select (building on first use) the program for ``nsets`` sets, ``clip``
        planes and the classification (``interpolated`` or corners).

        All three are compile-time constants so the compiler unrolls the
        per-set loop and indexes the palette blocks with constants, and a
        frame without clip planes runs no clip code (a loop over a uniform
        count cost ~20% on llvmpipe even at 0 planes; unrolled, ~3% per plane).
        """
        key = (nsets, clip, interpolated, sphere, tf2d, contour)
        if key not in self._programs:
            defines = {"NSETS": str(nsets)}
            if clip:
                defines["CLIP"] = str(clip)
            if interpolated:
                defines["INTERPOLATED"] = "1"
                defines["MIN_NORMAL_LENGTH"] = repr(float(MIN_NORMAL_LENGTH))
            if sphere:  # lit spheres (cluster/node/gl/spheres.py)
                defines |= {"SPHERES": "1", "SPHERE_SIZE": str(spheres.SIZE)}
            if tf2d:  # 2-D transfer functions (cluster/node/gl/transfer2d.py)
                defines |= {"TF2D": "1", "TF2D_ROWS": str(transfer2d.ROWS)}
            if contour:  # curvature contours (cluster/node/gl/contours.py)
                defines |= contours.DEFINES
            if self.palette_mode == "ubo":
                defines["PALETTE_UBO"] = "1"
            elif self.palette_mode == "ssbo":
                defines["PALETTE_SSBO"] = "1"
            try:
                program = self.ctx.program(
                    vertex_shader=shaders.source("quad.vert.glsl"),
                    fragment_shader=shaders.source("raycast.frag.glsl", defines),
                )
            except moderngl.Error as exc:
                raise RendererError(f"ray-cast shader failed to build: {exc}") from exc
            vao = self.ctx.vertex_array(program, [(self._vbo, "2f", "in_pos")])
            self._objects += [vao, program]
            self._programs[key] = (program, vao)
            self.program, self._vao = program, vao
            for name, value in self._static.items():
                self._set(name, value)
        self.program, self._vao = self._programs[key]

    def _set(self, name: str, value: Any) -> int:
        """Set a uniform if the compiler kept it; returns bytes sent."""
        try:
            uniform: Any = self.program[name]  # a Uniform: the shaders have no blocks here
        except KeyError:
            return 0
        if isinstance(value, np.ndarray):
            data = value.astype(np.float32).tobytes()
            uniform.write(data)
            return len(data)
        uniform.value = value
        return 4 * (len(value) if isinstance(value, tuple) else 1)

    def _interpolated_textures(self) -> tuple[moderngl.Texture3D, moderngl.Texture3D]:
        """The scalar and gradient textures of the interpolated classification.

        Made and uploaded on the first interpolated frame (counted with the
        voxels), so a renderer that only ever classifies at the corners sends
        and holds on the GPU nothing more (10 bytes a texel: two float16
        textures; the brick is referenced until then).
        """
        if self._interp_tex is None:
            assert self._pending is not None
            scalar, grad = packing.pack_interpolated_voxels(*self._pending)
            self._pending = None
            nz, ny, nx = scalar.shape
            texs = (
                self.ctx.texture3d((nx, ny, nz), 1, scalar.tobytes(), alignment=1, dtype="f2"),
                self.ctx.texture3d((nx, ny, nz), 4, grad.tobytes(), alignment=1, dtype="f2"),
            )
            for tex in texs:
                tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
                tex.repeat_x = tex.repeat_y = tex.repeat_z = False  # CLAMP_TO_EDGE
            self._objects += list(texs)
            self.stats["voxel_bytes_uploaded"] += scalar.nbytes + grad.nbytes
            self.stats["bytes_uploaded_total"] += scalar.nbytes + grad.nbytes
            self._interp_tex = texs
        return self._interp_tex

    def _pack(self, brick: Brick) -> np.ndarray:
        return packing.pack_voxels(brick)

    def _swap_voxels(self, brick: Brick, packed: np.ndarray) -> None:
        voxels = packed
        self._vox.write(voxels.tobytes(), alignment=1)
        self._count_upload(voxels.nbytes)
        directions = np.asarray(self._meta.directions)
        if self._interp_tex is None:
            self._pending = (brick, directions)
            return
        scalar, grad = packing.pack_interpolated_voxels(brick, directions)
        self._interp_tex[0].write(scalar.tobytes(), alignment=1)
        self._interp_tex[1].write(grad.tobytes(), alignment=1)
        self.stats["voxel_bytes_uploaded"] += scalar.nbytes + grad.nbytes
        self.stats["bytes_uploaded_total"] += scalar.nbytes + grad.nbytes

    # -- per frame -----------------------------------------------------------

    def _upload_palettes(self, table: np.ndarray) -> int:
        rows = table.shape[0]
        data = table.tobytes()
        if self.palette_mode == "ubo":
            # One buffer per set: a single buffer bound at offsets went wrong
            # on llvmpipe (Mesa 22) once it reached 64 KiB.
            per_set = packing.ROWS_PER_SET * 256 * 16
            if not self._ubos:
                self._ubos = [self.ctx.buffer(reserve=per_set, dynamic=True) for _ in range(8)]
                self._ubos.append(self.ctx.buffer(reserve=256 * 16, dynamic=True))
            k = (rows - 1) // packing.ROWS_PER_SET
            for i in range(k):
                self._ubos[i].write(data[i * per_set : (i + 1) * per_set])
            self._ubos[8].write(data[k * per_set :])
        elif self.palette_mode == "ssbo":
            if self._pal_tex is None or self._pal_rows != rows:
                if self._pal_tex is not None:
                    self._pal_tex.release()
                self._pal_tex = self.ctx.buffer(reserve=len(data), dynamic=True)
                self._pal_rows = rows
            self._pal_tex.write(data)
        else:
            if self._pal_tex is None or self._pal_rows != rows:
                if self._pal_tex is not None:
                    self._pal_tex.release()
                self._pal_tex = self.ctx.texture((256, rows), 4, dtype="f4")
                self._pal_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
                self._pal_rows = rows
            self._pal_tex.write(data)
        return len(data)

    def render(self, palettes: Palettes, camera: Camera, seed: int = 0) -> SparseImage:
        """The brick's premultiplied RGBA over its screen rectangle, as a SparseImage.

        ``seed`` selects the frame's lattice jitter (:mod:`cluster.style.sampling`;
        0: none); every brick of one frame must get the same seed.
        """
        t0 = time.perf_counter()
        occ, walk, rect = self._begin(palettes, camera, seed)
        W, H = int(camera.width), int(camera.height)
        x0, y0, w, h = rect
        if walk is None or w == 0 or h == 0:
            return self._empty_frame(camera, t0, palettes.hit_alpha > 0, last_readback_s=0.0)

        interp = bool(palettes.interpolated)
        if interp:
            table = packing.pack_interpolated_palettes(palettes)
        else:
            table = packing.pack_palettes(palettes)
        pal_bytes = self._upload_palettes(table)
        occ_bytes = 0
        dist = self._empty.update(occ)
        if dist is not None:
            self._occ.write(dist.tobytes())
            occ_bytes = dist.nbytes

        k = int(np.shape(palettes.tf)[0])
        sil = np.ascontiguousarray(palettes.sil_color, np.float32).reshape(k, 3)
        axis = np.ascontiguousarray(palettes.pos_axis, np.float32).reshape(k, 3)
        persp = camera.projection == "perspective"
        clip = clip_planes(camera)
        if len(clip) > MAX_CLIP:
            raise ValueError(f"at most {MAX_CLIP} clip planes, got {len(clip)}")
        sphere = spheres.wanted(palettes)
        two_d = transfer2d.wanted(palettes)
        cont = contours.wanted(palettes)
        self._use_program(
            k, clip=len(clip), interpolated=interp, sphere=sphere, tf2d=two_d, contour=cont
        )
        uniforms = {
            "u_eye": tuple(map(float, camera.eye)),
            "u_forward": tuple(map(float, camera.forward)),
            "u_hit_alpha": float(palettes.hit_alpha),
            "u_right": tuple(map(float, camera.right)),
            "u_up": tuple(map(float, camera.up)),
            "u_perspective": int(persp),
            "u_half": camera.half_extent(),
            "u_size": (float(W), float(H)),
            "u_rect_origin": (x0, y0),
            "u_rect_h": h,
            "u_ds": float(palettes.ds),
            "u_seed": int(seed),
            "u_clip": clip,  # CLIP = len(clip) is compiled in: the array has that length
            "u_corr_exp": float(palettes.corr_exponent),
            "u_view_dir": tuple(map(float, palettes.view_dir)),
            "u_radius": float(palettes.radius),
            "u_depth_near": tuple(map(float, palettes.depth_near)),
            "u_depth_far": tuple(map(float, palettes.depth_far)),
            "u_sil_color": sil,
            "u_pos_axis": axis,
            "u_walk_lo": tuple(walk[0]),
            "u_walk_hi": tuple(walk[1]),
        }
        if interp:
            uniforms |= {
                "u_lights": np.ascontiguousarray(palettes.lights, np.float32).reshape(3, 3),
                "u_tone_flat": np.ascontiguousarray(np.asarray(palettes.tone)[:, 255], np.float32),
                "u_sil_params": np.ascontiguousarray(palettes.sil_params, np.float32),
                "u_spec_params": np.ascontiguousarray(palettes.spec_params, np.float32),
                "u_spec_color": np.ascontiguousarray(palettes.spec_color, np.float32),
            }
        if sphere:
            uniforms |= spheres.uniforms(palettes)
            pal_bytes += self._spheres.upload(palettes)
        if two_d:
            pal_bytes += self._tf2d.upload(palettes)
        if cont:
            uniforms |= contours.uniforms(palettes)
            pal_bytes += self._contours.upload(palettes)
        uni_bytes = sum(self._set(name, value) for name, value in uniforms.items())

        with_depth = palettes.hit_alpha > 0
        fbo = (self._depth if with_depth else self._target).fbo_for(w, h)
        fbo.use()
        fbo.viewport = (0, 0, w, h)
        self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self._vox.use(0)
        self._occ.use(1)
        if interp:
            scal_tex, grad_tex = self._interpolated_textures()
            scal_tex.use(3)
            grad_tex.use(4)
        if self.palette_mode == "ubo":
            for i in range(8):
                self._ubos[min(i, k - 1)].bind_to_uniform_block(i)
            self._ubos[8].bind_to_uniform_block(8)
        elif self.palette_mode == "ssbo":
            self._pal_tex.bind_to_storage_buffer(0)
        else:
            self._pal_tex.use(2)
        self._vao.render(moderngl.TRIANGLE_STRIP)
        self.ctx.finish()  # so the read below times the readback alone
        t_read = time.perf_counter()
        raw = fbo.read(viewport=(0, 0, w, h), components=4, dtype="f4")
        readback_s = time.perf_counter() - t_read
        # Leave the default framebuffer bound: moderngl rebinds "the bound
        # framebuffer" after creating one, which is an error once ours is gone.
        self._default_fbo.use()
        data = np.frombuffer(raw, np.float32).reshape(h, w, 4)[::-1].copy()
        if with_depth:
            data = self._depth.with_depth(data, w, h)
        sent = (pal_bytes, occ_bytes, uni_bytes)
        return self._image(camera, rect, data, t0, sent, last_readback_s=readback_s)

    # -- lifetime ------------------------------------------------------------

    def release(self) -> None:
        """Free every GL object (and the context if this renderer made it); idempotent."""
        if self._released:
            return
        self._released = True
        for obj in [
            self._target.fbo,
            self._target.color,
            self._pal_tex,
            *self._ubos,
            self._spheres.tex,
            self._depth.fbo,
            self._depth.color,
            self._depth.depth,
            self._tf2d.tex,
            *self._contours.objects(),
            *self._objects,
        ]:
            if obj is not None:
                obj.release()
        self._objects.clear()
        self._programs.clear()
        self._ubos.clear()
        if self._own_ctx:
            self.ctx.release()
