"""Picture tests: a handful of small renders against committed reference PNGs.

Each case renders the built-in phantom (``builtin:phantom@48``, two bricks)
on the CPU backend (numba) from one oblique view and compares the 8-bit RGB
result with ``tests/pictures/<name>.png``:

- ``preset-<name>``: every style preset (:func:`cluster.style.presets.names`),
  112 x 112, through ``npr-cluster render``;
- ``draft``: one interactive draft (ratio 1/2, sample spacing 2) of a
  128 x 128 view, so a 64 x 64 grid, through the offline renderer's
  ``render_pass``;
- ``clip``: ``tone-silhouette`` with one oblique clip plane (the half nearer
  the eye cut away, so the sphere, block and rods inside show);
- ``multiset``: the three-set style ``multiset.json`` (a faint shell faded
  by view depth, a blue middle class, red dense parts with silhouettes).

The GL backend's ``illustration`` is held to the same reference and the
same tolerance. The tolerance, why it is what it is, and how to regenerate
the references (``make pictures``): ``docs/testing.md#picture-tests``. On a
failure ``test-artifacts/pictures/`` holds ``<name>.actual.png`` and
``<name>.diff.png`` (reference | actual | difference x16, red where a
channel is off by more than the per-pixel bound).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from cluster.cli import main
from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import DRAFT, Quality
from cluster.style import View, presets
from cluster.volume import open_prepared, resolve

pytestmark = pytest.mark.timeout(120)

REFERENCES = Path(__file__).resolve().parent
VOLUME = "builtin:phantom@48"
#: Two bricks, so every picture holds the visibility-order compositing; 64
#: texels per brick axis hold a half of the 48^3 phantom at full resolution.
WORKERS, BRICK = 2, 64
VIEW: dict[str, Any] = {"eye": [1.6, 1.0, 2.4], "size": [112, 112]}
#: Keeps ``0.2 x + z <= 0.1``: the half toward the eye (+z) is cut away.
CLIP = [[0.2, 0.0, 1.0, 0.1]]
DRAFT_VIEW: dict[str, Any] = {**VIEW, "size": [128, 128]}
DRAFT_QUALITY = Quality(DRAFT, ratio=0.5, spacing=2.0)

#: Largest difference of one channel of one pixel, in 8-bit levels.
MAX_LEVELS = 2
#: Largest mean absolute difference over all channels, in 8-bit levels.
MEAN_LEVELS = 0.1
#: Amplification of the difference panel of a diff image.
DIFF_GAIN = 16


@dataclass(frozen=True)
class Comparison:
    """How far an image is from its reference, in 8-bit levels."""

    max_levels: int
    mean_levels: float
    over: int  # pixels with a channel off by more than MAX_LEVELS

    @property
    def ok(self) -> bool:
        return self.max_levels <= MAX_LEVELS and self.mean_levels <= MEAN_LEVELS

    def __str__(self) -> str:
        return (
            f"max {self.max_levels} levels (bound {MAX_LEVELS}), "
            f"mean {self.mean_levels:.3f} levels (bound {MEAN_LEVELS}), "
            f"{self.over} pixels over the per-pixel bound"
        )


def compare(reference: np.ndarray, actual: np.ndarray) -> Comparison:
    """Per-channel absolute difference of two same-sized uint8 RGB images."""
    if reference.shape != actual.shape:
        raise ValueError(f"size {actual.shape} differs from the reference's {reference.shape}")
    diff = np.abs(reference.astype(np.int16) - actual.astype(np.int16))
    over = int(np.count_nonzero((diff > MAX_LEVELS).any(axis=2)))
    return Comparison(int(diff.max()), float(diff.mean()), over)


def diff_image(reference: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """``reference | actual | |difference| x DIFF_GAIN`` side by side, red where over the bound."""
    diff = np.abs(reference.astype(np.int16) - actual.astype(np.int16))
    panel = np.clip(diff * DIFF_GAIN, 0, 255).astype(np.uint8)
    panel[(diff > MAX_LEVELS).any(axis=2)] = (255, 0, 0)
    gap = np.full((reference.shape[0], 2, 3), 128, np.uint8)
    return np.concatenate([reference, gap, actual, gap, panel], axis=1)


def read_png(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def write_png(rgb: np.ndarray, path: Path) -> None:
    Image.fromarray(np.ascontiguousarray(rgb)).save(path, optimize=True)


def checker(references: Path, artifacts: Path, regenerate: bool, written: list[str]):
    """``check(name, rgb)``: compare ``rgb`` with ``references/<name>.png``, or rewrite it.

    On a failure ``artifacts/pictures`` gets ``<name>.actual.png`` and, when
    the sizes agree, ``<name>.diff.png``.
    """

    def check(name: str, rgb: np.ndarray) -> None:
        assert rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3
        ref_path = references / f"{name}.png"
        if regenerate:
            # Rewrite only when a pixel changed, so a new PNG encoder alone changes no file.
            if not ref_path.is_file() or not np.array_equal(read_png(ref_path), rgb):
                write_png(rgb, ref_path)
                written.append(ref_path.name)
            return
        if not ref_path.is_file():
            pytest.fail(
                f"no reference {ref_path}: run `make pictures` "
                "and look at the new image before committing it",
                pytrace=False,
            )
        reference = read_png(ref_path)
        out = artifacts / "pictures"
        if reference.shape != rgb.shape:
            out.mkdir(parents=True, exist_ok=True)
            write_png(rgb, out / f"{name}.actual.png")
            pytest.fail(
                f"{name}: size {rgb.shape[1]}x{rgb.shape[0]}, the reference's "
                f"{reference.shape[1]}x{reference.shape[0]}; image in {out}",
                pytrace=False,
            )
        result = compare(reference, rgb)
        if not result.ok:
            out.mkdir(parents=True, exist_ok=True)
            write_png(rgb, out / f"{name}.actual.png")
            write_png(diff_image(reference, rgb), out / f"{name}.diff.png")
            pytest.fail(
                f"{name}: {result}; images in {out} "
                "(`make pictures` rewrites the references when the change is intended)",
                pytrace=False,
            )

    return check


@pytest.fixture
def check_picture(artifacts, regenerate_pictures, written_pictures):
    """The :func:`checker` of this folder's references."""
    return checker(REFERENCES, artifacts, regenerate_pictures, written_pictures)


def render_cli(
    tmp_path: Path, style: str, view: dict[str, Any], backend: str = "cpu"
) -> np.ndarray:
    """``npr-cluster render VOLUME --style STYLE --view V.json --backend B``, read back."""
    view_path = tmp_path / "view.json"
    view_path.write_text(json.dumps(view))
    out = tmp_path / "out.png"
    argv = ["render", VOLUME, "--style", style, "--view", str(view_path), "-o", str(out)]
    argv += ["--workers", str(WORKERS), "--brick", str(BRICK), "--backend", backend, "--quiet"]
    assert main(argv) == 0
    return read_png(out)


@pytest.mark.parametrize("name", presets.names())
def test_preset(name, tmp_path, check_picture):
    check_picture(f"preset-{name}", render_cli(tmp_path, f"preset:{name}", VIEW))


def test_draft(check_picture):
    path = resolve(VOLUME, WORKERS, BRICK, progress=False)
    with OfflineRenderer(path, backend="cpu") as offline:
        style = presets.get("tone-silhouette", offline.meta)
        image, pal = offline.render_pass(style, View.from_dict(DRAFT_VIEW), DRAFT_QUALITY)
    rgb = to_rgb8(image, pal.background)
    assert rgb.shape == (64, 64, 3)  # the reduced grid, as a draft is sent
    check_picture("draft", rgb)


def test_clip(tmp_path, check_picture):
    check_picture("clip", render_cli(tmp_path, "preset:tone-silhouette", {**VIEW, "clip": CLIP}))


def test_multiset(tmp_path, check_picture):
    style = REFERENCES / "multiset.json"
    assert len(json.loads(style.read_text())["sets"]) == 3
    check_picture("multiset", render_cli(tmp_path, str(style), VIEW))


@pytest.mark.gl
@pytest.mark.usefixtures("ctx")  # skips (or fails under NPR_REQUIRE=gl) without headless GL
def test_gl_backend_matches_the_cpu_pictures(tmp_path):
    """The GL renderer (llvmpipe here) meets the CPU backend's reference within the tolerance."""
    rgb = render_cli(tmp_path, "preset:illustration", VIEW, backend="gl")
    result = compare(read_png(REFERENCES / "preset-illustration.png"), rgb)
    assert result.ok, f"GL backend: {result}"


# ------------------------------------------------------ the tolerance itself


def _tone_silhouette(tmp_path: Path, change) -> str:
    """``tone-silhouette`` for the phantom with ``change(set)`` applied, as a style file."""
    with open_prepared(resolve(VOLUME, WORKERS, BRICK, progress=False)) as pf:
        doc = presets.document("tone-silhouette", pf.meta)
    change(doc["sets"][0])
    path = tmp_path / "style.json"
    path.write_text(json.dumps(doc))
    return str(path)


def _wider_silhouette(s: dict[str, Any]) -> None:
    assert s["silhouette"]["width"] == 0.25
    s["silhouette"] = {**s["silhouette"], "width": 0.26}


def _more_opaque(s: dict[str, Any]) -> None:
    s["transfer"]["points"] = [[*p[:4], p[4] * 1.02] for p in s["transfer"]["points"]]


@pytest.mark.parametrize(
    ("change", "bound"),
    [(_wider_silhouette, "max"), (_more_opaque, "mean")],
    ids=["silhouette-width-0.26", "opacity-x1.02"],
)
def test_a_slightly_changed_style_is_rejected(tmp_path, change, bound):
    """Two small changes to ``tone-silhouette``, each caught by one of the two bounds.

    A 4% wider silhouette moves the outline (a few hundred pixels off by
    3..6 levels: the per-pixel bound); 2% more opacity everywhere shifts
    most of the object by one or two levels (the mean bound).
    """
    rgb = render_cli(tmp_path, _tone_silhouette(tmp_path, change), VIEW)
    result = compare(read_png(REFERENCES / "preset-tone-silhouette.png"), rgb)
    assert not result.ok, f"{change.__name__} passed as the reference: {result}"
    if bound == "max":
        assert result.max_levels > MAX_LEVELS, result
    else:
        assert result.max_levels <= MAX_LEVELS and result.mean_levels > MEAN_LEVELS, result


def test_compare_bounds():
    rng = np.random.default_rng(7)
    ref = rng.integers(3, 253, size=(16, 16, 3), dtype=np.uint8)
    assert compare(ref, ref) == Comparison(0, 0.0, 0)
    # Rounding noise (5% of the channels off by one level either way) passes.
    noise = rng.choice(np.array([-1, 1], np.int16), size=ref.shape)
    noise[rng.random(ref.shape) >= 0.05] = 0
    assert np.count_nonzero(noise) > 0
    assert compare(ref, (ref + noise).astype(np.uint8)).ok
    # Every channel off by one level fails on the mean.
    result = compare(ref, (ref + 1).astype(np.uint8))
    assert (result.max_levels, result.ok) == (1, False)
    # One channel of one pixel off by MAX_LEVELS + 1 fails on the maximum.
    one = ref.copy()
    one[5, 9, 1] += MAX_LEVELS + 1
    result = compare(ref, one)
    assert (result.max_levels, result.over, result.ok) == (MAX_LEVELS + 1, 1, False)
    with pytest.raises(ValueError, match="size"):
        compare(ref, ref[:8])


def test_diff_image_marks_pixels_over_the_bound():
    ref = np.full((4, 4, 3), 100, np.uint8)
    act = ref.copy()
    act[1, 2] = (100, 100 + MAX_LEVELS + 1, 100)
    act[3, 0] = (101, 100, 100)
    img = diff_image(ref, act)
    assert img.shape == (4, 3 * 4 + 2 * 2, 3)
    panel = img[:, -4:]
    assert tuple(panel[1, 2]) == (255, 0, 0)
    assert tuple(panel[3, 0]) == (DIFF_GAIN, 0, 0)
    assert np.count_nonzero(panel) == 2  # the red pixel's R and the small difference's R


def test_a_failure_writes_the_diff_image(tmp_path):
    refs, arts = tmp_path / "refs", tmp_path / "artifacts"
    refs.mkdir()
    ref = np.full((8, 8, 3), 200, np.uint8)
    write_png(ref, refs / "case.png")
    check = checker(refs, arts, regenerate=False, written=[])
    check("case", ref.copy())  # equal: passes, writes nothing
    assert not arts.exists()
    changed = ref.copy()
    changed[2, 3] = (200, 190, 200)
    with pytest.raises(pytest.fail.Exception, match="max 10 levels"):
        check("case", changed)
    assert np.array_equal(read_png(arts / "pictures" / "case.actual.png"), changed)
    diff = read_png(arts / "pictures" / "case.diff.png")
    assert diff.shape == (8, 3 * 8 + 4, 3)
    assert tuple(diff[2, -8 + 3]) == (255, 0, 0)
    with pytest.raises(pytest.fail.Exception, match="size 4x8"):
        check("case", ref[:, :4])
    with pytest.raises(pytest.fail.Exception, match="make pictures"):
        check("missing", ref)


def test_regenerating_rewrites_only_changed_pictures(tmp_path):
    ref = np.full((8, 8, 3), 200, np.uint8)
    written: list[str] = []
    check = checker(tmp_path, tmp_path / "artifacts", regenerate=True, written=written)
    check("case", ref)
    assert written == ["case.png"]
    stamp = (tmp_path / "case.png").stat().st_mtime_ns
    check("case", ref.copy())
    assert written == ["case.png"] and (tmp_path / "case.png").stat().st_mtime_ns == stamp
    changed = ref.copy()
    changed[0, 0] = 0
    check("case", changed)
    assert written == ["case.png", "case.png"]
    assert np.array_equal(read_png(tmp_path / "case.png"), changed)
