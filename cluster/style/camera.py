"""The camera both renderers use: basis, pixel centres, rays, matrices.

Conventions (docs/contract.md#conventions, #view-document): view space is
OpenGL eye space (x right, y up, z toward the viewer); pixel ``(px, py)`` has
``py = 0`` at the top and its centre at
``ndc = ((px + 0.5) / W * 2 - 1, 1 - (py + 0.5) / H * 2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from cluster.style.view import View


def _unit(v: np.ndarray) -> np.ndarray:
    return v / math.sqrt(float(v @ v))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~10 us of argument handling; palettes are built every frame.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def unit_planes(planes: ArrayLike) -> np.ndarray:
    """``(n, 4)`` float64 planes ``(nx, ny, nz, d)`` scaled to unit normals (same half-spaces)."""
    a = np.asarray(planes, dtype=np.float64).reshape(-1, 4)
    return np.asarray(a / np.linalg.norm(a[:, :3], axis=1, keepdims=True))


@dataclass(frozen=True)
class Camera:
    """An orthonormal camera basis plus projection, built from a :class:`View`."""

    eye: np.ndarray  # (3,) world
    center: np.ndarray  # (3,) world
    forward: np.ndarray  # (3,) unit, eye toward center
    right: np.ndarray  # (3,) unit
    up: np.ndarray  # (3,) unit, orthogonal to forward and right
    projection: str  # "orthographic" | "perspective"
    width: int
    height: int
    ortho_height: float  # visible world height (orthographic)
    fov_y: float  # vertical field of view in degrees (perspective)
    #: (n, 4) clip planes ``(nx, ny, nz, d)`` with unit normals: a sample ``p`` is
    #: kept where ``n . p <= d`` for every plane (0 planes: nothing clipped).
    clip: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @classmethod
    def from_view(cls, view: View) -> Camera:
        eye = np.asarray(view.eye, dtype=np.float64)
        center = np.asarray(view.center, dtype=np.float64)
        forward = _unit(center - eye)
        right = _unit(_cross(forward, np.asarray(view.up, dtype=np.float64)))
        up = _cross(right, forward)
        return cls(
            eye=eye,
            center=center,
            forward=forward,
            right=right,
            up=up,
            projection=view.projection,
            width=view.size[0],
            height=view.size[1],
            ortho_height=float(view.ortho_height),
            fov_y=float(view.fov_y),
            clip=unit_planes(getattr(view, "clip", ())),
        )

    @property
    def aspect(self) -> float:
        return self.width / self.height

    @property
    def rotation(self) -> np.ndarray:
        """3x3 world -> view rotation (rows right, up, -forward)."""
        return np.stack([self.right, self.up, -self.forward])

    @property
    def view_matrix(self) -> np.ndarray:
        """4x4 world -> view matrix (rows right, up, -forward; eye to the origin)."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = -self.rotation @ self.eye
        return m

    def to_world(self, v_view: np.ndarray) -> np.ndarray:
        """Rotate view-space direction(s) ``(..., 3)`` to world space."""
        return np.asarray(np.asarray(v_view, dtype=np.float64) @ self.rotation)

    def pixel_ndc(self) -> tuple[np.ndarray, np.ndarray]:
        """NDC x and y of every pixel centre, each ``(H, W)``; row 0 is the top."""
        px = (np.arange(self.width) + 0.5) / self.width * 2 - 1
        py = 1 - (np.arange(self.height) + 0.5) / self.height * 2
        nx, ny = np.meshgrid(px, py)
        return nx, ny

    def half_extent(self) -> tuple[float, float]:
        """``(half_w, half_h)``: the frame's half width and height on the image plane.

        World units for an orthographic camera; for a perspective one, at unit
        distance along ``forward`` (the tangents of the half angles). The pixel
        at ndc ``(nx, ny)`` looks through ``nx * half_w`` right and ``ny * half_h``
        up; every renderer and the screen rectangle take the extent from here.
        """
        if self.projection == "orthographic":
            half_h = self.ortho_height / 2
        else:
            half_h = math.tan(math.radians(self.fov_y) / 2)
        return half_h * self.aspect, half_h

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions per pixel, each ``(H, W, 3)`` world."""
        nx, ny = self.pixel_ndc()
        nx = nx[..., None]
        ny = ny[..., None]
        half_w, half_h = self.half_extent()
        if self.projection == "orthographic":
            origins = self.eye + nx * half_w * self.right + ny * half_h * self.up
            dirs = np.broadcast_to(self.forward, origins.shape).copy()
        else:
            d = self.forward + nx * half_w * self.right + ny * half_h * self.up
            dirs = d / np.linalg.norm(d, axis=-1, keepdims=True)
            origins = np.broadcast_to(self.eye, dirs.shape).copy()
        return origins, dirs

    def eye_direction(self) -> np.ndarray:
        """V: unit vector from the volume's centre (world origin) toward the eye.

        Orthographic cameras have their eye at infinity, so V = -forward.
        """
        if self.projection == "orthographic":
            return -self.forward
        n = np.linalg.norm(self.eye)
        if n < 1e-9:  # eye inside at the centre: fall back to the view axis
            return -self.forward
        return np.asarray(self.eye / n)
