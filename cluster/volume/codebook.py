"""The 240-direction normal codebook and its O(1) nearest-direction lookup.

Construction (deterministic, no randomness): the frequency-5 geodesic
subdivision of the icosahedron has 252 vertices; dropping the 12 original
(5-valent) vertices leaves 240, which a few spherical Lloyd iterations over a
fixed Fibonacci point set then even out. The result is stored beside this
module (``directions.npy``) and rebuilt by :func:`build_codebook` when absent.

Lookup: a cube map. Every direction falls on one face of the unit cube, in one
cell of a ``G x G`` grid on that face. Each cell holds the short list of
codebook vectors that can be nearest to *any* direction in the cell (a
conservative angular bound, so the answer is exactly the brute-force nearest);
only those few dot products are evaluated per vector.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

K = 240
NO_GRADIENT = 255
GRID = 64  # cube-map cells per face side
_STORED = Path(__file__).with_name("directions.npy")


def _icosahedron() -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    phi = (1.0 + 5.0**0.5) / 2.0
    v = []
    for a in (-1.0, 1.0):
        for b in (-phi, phi):
            v += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    verts = np.array(v)
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    # Faces: triples of mutually adjacent vertices (edge length is the minimum distance).
    d = np.linalg.norm(verts[:, None] - verts[None], axis=2)
    edge = d[d > 1e-9].min()
    adj = np.abs(d - edge) < 1e-6
    faces = [
        (i, j, k)
        for i in range(12)
        for j in range(i + 1, 12)
        for k in range(j + 1, 12)
        if adj[i, j] and adj[j, k] and adj[i, k]
    ]
    return verts, faces


def _geodesic(freq: int) -> np.ndarray:
    """Vertices of the frequency-``freq`` subdivided icosahedron, on the sphere."""
    verts, faces = _icosahedron()
    points = []
    for i, j, k in faces:
        a, b, c = verts[i], verts[j], verts[k]
        for p in range(freq + 1):
            for q in range(freq + 1 - p):
                r = freq - p - q
                points.append((p * a + q * b + r * c) / freq)
    pts = np.array(points)
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    # Shared edge/corner points appear several times: keep one of each.
    keys = np.round(pts, 9)
    _, first = np.unique(keys, axis=0, return_index=True)
    return pts[np.sort(first)]


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    theta = np.pi * (1.0 + 5.0**0.5) * i
    return np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=1)


def build_codebook(iterations: int = 80, samples: int = 200_000) -> np.ndarray:
    """Build the (240, 3) codebook from scratch (deterministic; a few seconds)."""
    from scipy.spatial import cKDTree

    pts = _geodesic(5)
    verts, _ = _icosahedron()
    is_corner = (pts @ verts.T).max(axis=1) > 1.0 - 1e-9
    code = pts[~is_corner]
    assert code.shape == (K, 3)
    sample = _fibonacci(samples)
    for _ in range(iterations):
        _, nearest = cKDTree(code).query(sample)
        sums = np.zeros_like(code)
        np.add.at(sums, nearest, sample)
        code = sums / np.linalg.norm(sums, axis=1, keepdims=True)
    # A canonical order (by z, then y, then x, rounded) so the file is stable.
    order = np.lexsort(np.round(code, 6).T)
    return np.ascontiguousarray(code[order])


@functools.cache
def directions() -> np.ndarray:
    """The (240, 3) float64 unit codebook vectors (x, y, z); entry j is normal N_j."""
    if _STORED.is_file():
        code = np.load(_STORED)
    else:
        code = build_codebook()
    code = np.asarray(code, dtype=np.float64)
    code.setflags(write=False)
    return code


def angular_errors(vectors: np.ndarray, code: np.ndarray | None = None) -> np.ndarray:
    """Angle in degrees between each unit vector and its nearest codebook vector."""
    if code is None or np.array_equal(code, directions()):
        nearest = directions()[direction_index(vectors)]
        dots = np.einsum("ij,ij->i", vectors, nearest)
    else:
        dots = np.concatenate(
            [(vectors[i : i + 65536] @ code.T).max(axis=1) for i in range(0, len(vectors), 65536)]
        )
    return np.asarray(np.degrees(np.arccos(np.clip(dots, -1.0, 1.0))))


def random_directions(n: int, seed: int = 0) -> np.ndarray:
    """``n`` uniformly random unit vectors from a fixed seed."""
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return np.asarray(v / np.linalg.norm(v, axis=1, keepdims=True))


def codebook_errors(code: np.ndarray | None = None, n: int = 200_000) -> tuple[float, float]:
    """Mean and max angular error (degrees) over ``n`` random directions."""
    err = angular_errors(random_directions(n, seed=12345), code)
    return float(err.mean()), float(err.max())


# ---------------------------------------------------------------- cube map


def _face_coords(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face number (0..5), and the two in-face coordinates in [-1, 1]."""
    a = np.abs(v)
    major = np.argmax(a, axis=-1)
    big = np.take_along_axis(a, major[..., None], axis=-1)[..., 0]
    sign = np.take_along_axis(v, major[..., None], axis=-1)[..., 0] < 0
    face = major * 2 + sign
    # In-face axes: the two other axes in cyclic order.
    ua = (major + 1) % 3
    va = (major + 2) % 3
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.take_along_axis(v, ua[..., None], axis=-1)[..., 0] / big
        w = np.take_along_axis(v, va[..., None], axis=-1)[..., 0] / big
    return face, u, w


def _cell_dirs(face: int, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    major, sign = divmod(face, 2)
    out = np.empty(u.shape + (3,))
    out[..., major] = -1.0 if sign else 1.0
    out[..., (major + 1) % 3] = u
    out[..., (major + 2) % 3] = w
    return np.asarray(out / np.linalg.norm(out, axis=-1, keepdims=True))


@functools.cache
def _lookup() -> tuple[np.ndarray, np.ndarray]:
    """Per cell: candidate codebook indices (padded) and their count."""
    code = directions()
    g = GRID
    edges = np.linspace(-1.0, 1.0, g + 1)
    centres = (edges[:-1] + edges[1:]) / 2
    orders: list[np.ndarray] = []
    counts: list[np.ndarray] = []
    for face in range(6):
        uc, wc = np.meshgrid(centres, centres, indexing="ij")
        m = _cell_dirs(face, uc, wc).reshape(-1, 3)
        # Angular radius of each cell around its centre: the largest corner angle.
        rho = np.zeros(len(m))
        for du in (0, 1):
            for dw in (0, 1):
                uu, ww = np.meshgrid(edges[du : g + du], edges[dw : g + dw], indexing="ij")
                corner = _cell_dirs(face, uu, ww).reshape(-1, 3)
                ang = np.arccos(np.clip((corner * m).sum(1), -1, 1))
                rho = np.maximum(rho, ang)
        ang = np.arccos(np.clip(m @ code.T, -1.0, 1.0))  # (cells, K)
        bound = ang.min(axis=1) + 2.0 * rho + 1e-6
        mask = ang <= bound[:, None]
        counts.append(mask.sum(axis=1))
        # Candidates of each cell in index order (stable sort puts the True entries
        # first); sorted face by face, so the peak is one face's (cells, K), not six.
        order = np.argsort(~mask, axis=1, kind="stable")[:, : counts[-1].max()]
        orders.append(order.astype(np.uint8))  # a copy: the full argsort is freed
    count = np.concatenate(counts)
    width = int(count.max())
    order = np.concatenate(
        [np.pad(o, ((0, 0), (0, width - o.shape[1])), mode="edge") for o in orders]
    )
    pad = np.arange(width)[None, :] >= count[:, None]
    cand = np.where(pad, order[:, :1], order).astype(np.uint8)
    return cand, count.astype(np.uint8)


def direction_index(vectors: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Index of the nearest codebook direction for each vector (x, y, z), uint8.

    ``vectors`` has shape ``(..., 3)`` and need not be unit length; 255 where
    the length is ``<= eps``. The answer equals ``argmax(v_hat @ directions().T)``
    (ties to the lower index) but costs a cube-map lookup plus a few dot products.
    Float32 input is evaluated in float32.
    """
    v = np.asarray(vectors)
    if v.shape[-1:] != (3,):
        raise ValueError(f"vectors must have shape (..., 3), got {v.shape}")
    if v.dtype != np.float32:
        v = v.astype(np.float64)
    shape = v.shape[:-1]
    flat = v.reshape(-1, 3)
    out = np.full(flat.shape[0], NO_GRADIENT, dtype=np.uint8)
    norm2 = np.einsum("ij,ij->i", flat, flat)
    ok = norm2 > eps * eps
    sel = flat[ok] if not ok.all() else flat
    if sel.shape[0]:
        out[ok] = _nearest(sel)
    return out.reshape(shape)


def _nearest(v: np.ndarray) -> np.ndarray:
    cand, count = _lookup()
    code = directions().astype(v.dtype)
    g = GRID
    face, u, w = _face_coords(v)
    iu = np.clip(((u + 1.0) * (g / 2)).astype(np.int32), 0, g - 1)
    iw = np.clip(((w + 1.0) * (g / 2)).astype(np.int32), 0, g - 1)
    cell = (face * g + iu) * g + iw
    best = cand[cell, 0].astype(np.intp)
    multi = np.flatnonzero(count[cell] > 1)
    if multi.size:
        vm = v[multi]
        cm = cand[cell[multi]]  # (m, width)
        nc = count[cell[multi]]
        bi = cm[:, 0].astype(np.intp)
        bd = np.einsum("ij,ij->i", vm, code[bi])
        for c in range(1, cm.shape[1]):
            live = np.flatnonzero(nc > c)
            if not live.size:
                break
            ci = cm[live, c].astype(np.intp)
            d = np.einsum("ij,ij->i", vm[live], code[ci])
            # Ties go to the lower index, as argmax over the whole codebook does.
            better = (d > bd[live]) | ((d == bd[live]) & (ci < bi[live]))
            upd = live[better]
            bd[upd] = d[better]
            bi[upd] = ci[better]
        best[multi] = bi
    return np.asarray(best.astype(np.uint8))
