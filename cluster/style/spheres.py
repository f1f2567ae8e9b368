"""Lit spheres (matcaps): a set's shading read from a sphere image (docs/contract.md#lit-sphere).

::

    sets[k].lit_sphere.image --resolve--> SIZE x SIZE x 3 bytes (the sphere table)
        built-in name   generated here (clay, metal, toon, gooch)
        "upload:<id>"   an image the service took (register_upload)
        anything else   a PNG file path (relative to the working directory);
                        never read for a style that came over the network
                        (:func:`files_refused`): there only built-ins,
                        uploads and carried pixels resolve

The host resolves the image once, when the style is set, and the document
carries the table (``pixels``: the image it came from and the bytes in
base64), so every worker builds its palettes from the style broadcast alone
and never reads a file. Built-ins carry no pixels: every rank generates them.

A normal ``n`` (unit, pointing from high values to low: outward of a dense
object) reads the disc at its eye-space ``x = n . right``, ``y = n . up``:
:func:`lookup`, bilinear over the table's texel centres.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import hashlib
import io
from collections.abc import Iterator, Mapping
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, UnidentifiedImageError

from cluster.style import _check as ck
from cluster.style.errors import StyleError

#: Edge of the sphere table in texels (every image is resampled to it).
SIZE = 64
BUILTINS = ("clay", "metal", "toon", "gooch")
UPLOAD_PREFIX = "upload:"
#: The largest PNG accepted (bytes of the file; pixels along either side).
MAX_PNG_BYTES = 16 * 1024 * 1024
MAX_PNG_SIDE = 4096
#: Uploads the process keeps (the oldest go first).
MAX_UPLOADS = 64
_TABLE_BYTES = SIZE * SIZE * 3
_UPLOADS: dict[str, bytes] = {}
#: False while a style from a client is parsed: image paths are then refused.
_READ_FILES: ContextVar[bool] = ContextVar("read_sphere_files", default=True)

E = StyleError


@dataclass(frozen=True)
class SpherePixels:
    """A resolved user image: the ``image`` it came from and its table in base64."""

    of: str
    rgb: str


@dataclass(frozen=True)
class LitSphere:
    """``LitSphere_k(x, y)``: replaces Tone and Spec of its set when enabled."""

    enabled: bool = False
    image: str = "clay"
    pixels: SpherePixels | None = None

    @staticmethod
    def parse(d: Any, path: str) -> LitSphere:
        d = ck.mapping(d, path, E, ["enabled", "image", "pixels"])
        c = ck.child
        enabled = ck.boolean(d.get("enabled", False), c(path, "enabled"), E)
        where = c(path, "image")
        image = ck.string(d.get("image", LitSphere.image), where, E, max_len=1024)
        if image in BUILTINS:
            return LitSphere(enabled, image)
        raw = d.get("pixels")
        if isinstance(raw, Mapping) and raw.get("of") == image:
            rgb = raw.get("rgb")
            if not isinstance(rgb, str) or len(_decode(rgb)) != _TABLE_BYTES:
                ck.fail(E, f"{c(path, 'pixels')} must hold {SIZE}x{SIZE} RGB bytes in base64")
            return LitSphere(enabled, image, SpherePixels(image, rgb))
        if image.startswith(UPLOAD_PREFIX):
            table = _UPLOADS.get(image)
            if table is None:
                ck.fail(E, f"{where}: no uploaded sphere {image!r} (upload the PNG first)")
        elif not _READ_FILES.get():
            ck.fail(E, f"{where}: {image!r} is neither a built-in sphere ({', '.join(BUILTINS)}) "
                    "nor an upload; the service reads no image file a client names: "
                    "upload the PNG (upload_sphere) and use the name it replies with")  # fmt: skip
        else:
            try:
                table = read_png(Path(image).read_bytes())
            except FileNotFoundError:
                ck.fail(E, f"{where}: no built-in sphere or file {image!r} (built-ins: "
                        f"{', '.join(BUILTINS)})")  # fmt: skip
            except (OSError, ValueError) as exc:
                ck.fail(E, f"{where}: {image!r}: {exc}")
        text = base64.b64encode(table).decode("ascii")
        return LitSphere(enabled, image, SpherePixels(image, text))

    def table(self) -> np.ndarray:
        """The sphere table, ``(SIZE, SIZE, 3)`` float64 in [0, 1] (read-only)."""
        rgb = self.pixels.rgb if self.pixels is not None else ""
        return _table(self.image, rgb)


@contextlib.contextmanager
def files_refused() -> Iterator[None]:
    """Within it, a sphere ``image`` that names a file is an error instead of a read
    (the host parses clients' styles so: a client cannot make it open a path)."""
    token = _READ_FILES.set(False)
    try:
        yield
    finally:
        _READ_FILES.reset(token)


def _decode(text: str) -> bytes:
    try:
        return base64.b64decode(text, validate=True)
    except ValueError:
        return b""


@functools.lru_cache(maxsize=32)
def _table(image: str, rgb: str) -> np.ndarray:
    raw = builtin(image) if not rgb else np.frombuffer(_decode(rgb), np.uint8)
    out = raw.reshape(SIZE, SIZE, 3).astype(np.float64) / 255.0
    out.setflags(write=False)
    return out


def read_png(data: bytes) -> bytes:
    """A square PNG's pixels as the ``SIZE x SIZE`` RGB table (bytes, row 0 at the top).

    Alpha is dropped; another size is resampled by area averaging (Pillow's
    box filter). Raises ``ValueError`` saying what is wrong.
    """
    if len(data) > MAX_PNG_BYTES:
        raise ValueError(f"larger than {MAX_PNG_BYTES} bytes")
    try:
        img = Image.open(io.BytesIO(data))
    except UnidentifiedImageError:
        raise ValueError("not an image (a PNG file is needed)") from None
    if img.format != "PNG":
        raise ValueError(f"not a PNG image (it is {img.format})")
    w, h = img.size
    if w != h:
        raise ValueError(f"not square ({w}x{h} pixels)")
    if w > MAX_PNG_SIDE:
        raise ValueError(f"larger than {MAX_PNG_SIDE}x{MAX_PNG_SIDE} pixels ({w}x{h})")
    try:
        rgb = img.convert("RGB")
        if w != SIZE:
            rgb = rgb.resize((SIZE, SIZE), Image.Resampling.BOX)
        return bytes(np.asarray(rgb, np.uint8).tobytes())
    except OSError as exc:
        raise ValueError(f"cannot be decoded ({exc})") from None


def register_upload(data: bytes) -> str:
    """Validate an uploaded PNG and keep its table; returns the name to put in ``image``.

    The name is the content's digest, so uploading the same bytes again gives
    the same name. Raises :class:`StyleError` for a bad image.
    """
    try:
        table = read_png(bytes(data))
    except ValueError as exc:
        raise StyleError(f"sphere upload: {exc}") from None
    name = UPLOAD_PREFIX + hashlib.sha256(table).hexdigest()[:16]
    _UPLOADS.pop(name, None)
    _UPLOADS[name] = table
    while len(_UPLOADS) > MAX_UPLOADS:
        _UPLOADS.pop(next(iter(_UPLOADS)))
    return name


def lookup(table: np.ndarray, x: Any, y: Any) -> np.ndarray:
    """The sphere colour at eye-space ``(x, y)``: ``(..., 3)``.

    The disc spans the table: ``(x, y)`` is read at ``u = (x + 1) / 2``
    across and ``v = (1 - y) / 2`` down, bilinear between the texel centres
    (texel ``(i, j)`` at ``((j + 0.5) / SIZE, (i + 0.5) / SIZE)``), clamped at
    the edges.
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    s = table.shape[0]
    cx = np.clip((x + 1.0) * (0.5 * s) - 0.5, 0.0, s - 1.0)
    cy = np.clip((1.0 - y) * (0.5 * s) - 0.5, 0.0, s - 1.0)
    j0 = np.minimum(np.floor(cx).astype(np.int64), s - 2)
    i0 = np.minimum(np.floor(cy).astype(np.int64), s - 2)
    fx = (cx - j0)[..., None]
    fy = (cy - i0)[..., None]
    top = table[i0, j0] * (1.0 - fx) + table[i0, j0 + 1] * fx
    bottom = table[i0 + 1, j0] * (1.0 - fx) + table[i0 + 1, j0 + 1] * fx
    return np.asarray(top * (1.0 - fy) + bottom * fy)


def disc(size: int = SIZE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit normal ``(x, y, z)`` at each texel centre; outside the disc, at its rim."""
    c = (np.arange(size) + 0.5) / size
    x = np.broadcast_to(2.0 * c[None, :] - 1.0, (size, size))
    y = np.broadcast_to(1.0 - 2.0 * c[:, None], (size, size))
    r = np.hypot(x, y)
    scale = np.where(r > 1.0, 1.0 / np.maximum(r, 1e-12), 1.0)
    x, y = x * scale, y * scale
    return x, y, np.sqrt(np.maximum(0.0, 1.0 - x * x - y * y))


def _lit(x: np.ndarray, y: np.ndarray, z: np.ndarray, light: Any) -> np.ndarray:
    lx, ly, lz = np.asarray(light, np.float64) / np.linalg.norm(light)
    return np.asarray(x * lx + y * ly + z * lz)


def _mix(a: Any, b: Any, t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)[..., None]
    return np.asarray(np.asarray(a) * (1.0 - t) + np.asarray(b) * t)


def builtin(name: str) -> np.ndarray:
    """A built-in sphere as ``(SIZE, SIZE, 3)`` uint8, generated (no image files)."""
    x, y, z = disc()
    key = (-0.45, 0.55, 0.7)
    ndl = _lit(x, y, z, key)
    hl = np.maximum(_lit(x, y, z, (-0.2, 0.3, 1.0)), 0.0)  # half vector of key and eye
    if name == "clay":  # warm diffuse with a soft rim light
        rim = (1.0 - z) ** 3
        col = _mix((0.30, 0.18, 0.14), (0.90, 0.70, 0.55), 0.5 + 0.5 * ndl)
        col = col + 0.25 * rim[..., None] * np.array([0.9, 0.9, 1.0])
    elif name == "metal":  # a chrome-like environment: sky above, floor below
        ry = 2.0 * z * y  # the reflected view ray's height
        sky = _mix((0.55, 0.60, 0.70), (0.95, 0.97, 1.0), ry)
        floor = _mix((0.35, 0.30, 0.25), (0.08, 0.08, 0.09), -ry * 2.0)
        col = np.where((ry >= 0.0)[..., None], sky, floor)
        col = col + (hl**60)[..., None]
    elif name == "toon":  # three flat bands and a hard highlight
        level = np.select([ndl > 0.55, ndl > 0.0], [1.0, 0.7], 0.4)
        col = level[..., None] * np.array([0.95, 0.45, 0.30])
        col = np.where((hl > 0.97)[..., None], 1.0, col)
    elif name == "gooch":  # cool to warm (Gooch et al. 1998)
        col = _mix((0.15, 0.25, 0.65), (0.95, 0.75, 0.25), 0.5 + 0.5 * ndl)
        col = col + 0.6 * (hl**40)[..., None]
    else:
        raise ValueError(f"no built-in sphere {name!r} (built-ins: {', '.join(BUILTINS)})")
    return np.asarray(np.round(np.clip(col, 0.0, 1.0) * 255.0), np.uint8)


def sphere_tables(sets: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per set: lit sphere on? ``(K,)`` float32 and the tables ``(K, SIZE, SIZE, 3)`` float32
    (zeros for a set without one)."""
    on = np.array([float(rs.lit_sphere.enabled) for rs in sets], np.float32)
    tables = np.zeros((len(on), SIZE, SIZE, 3), np.float32)
    for i, rs in enumerate(sets):
        if rs.lit_sphere.enabled:
            tables[i] = rs.lit_sphere.table()
    return on, tables


def replace_tone(
    tone: np.ndarray,
    spec: np.ndarray,
    strength: np.ndarray,
    on: np.ndarray,
    tables: np.ndarray,
    normals: np.ndarray,
    camera: Any,
) -> None:
    """In place, for every set with a lit sphere: ``tone[k, d]`` the sphere at ``N_d``'s
    eye-space ``(x, y)`` (direction indices >= 240, "no gradient": the disc's centre),
    no highlight (``spec[k] = 0``, ``strength[k] = 0``)."""
    n = len(normals)
    ex, ey = _eye_xy(normals, camera)
    for k in np.flatnonzero(on):
        table = tables[k].astype(np.float64)
        tone[k, :n] = lookup(table, ex, ey)
        tone[k, n:] = lookup(table, 0.0, 0.0)
        spec[k] = 0.0
        strength[k] = 0.0


def shade_normals(
    sphere: LitSphere, normals: np.ndarray, lit: np.ndarray, camera: Any
) -> np.ndarray:
    """The sphere colour ``(S, 3)`` at unit ``normals`` ``(S, 3)``; where not ``lit``, at the
    disc's centre (the references' statement of the model)."""
    x, y = _eye_xy(normals, camera)
    return lookup(sphere.table(), np.where(lit, x, 0.0), np.where(lit, y, 0.0))


def _eye_xy(normals: np.ndarray, camera: Any) -> tuple[np.ndarray, np.ndarray]:
    """The eye-space ``(x, y)`` of ``normals`` ``(..., 3)``: their dot products with the
    camera's world right and up (where they read the disc)."""
    x = normals @ np.asarray(camera.right, np.float64)
    y = normals @ np.asarray(camera.up, np.float64)
    return x, y
