"""The gallery's feature strips (tiny phantom, GL) and the image links of docs/style.md."""

from __future__ import annotations

import re
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cluster import gallery

ROOT = Path(__file__).resolve().parents[2]
STYLE_MD = ROOT / "docs" / "style.md"
TINY = {"source": "builtin:phantom@24", "brick": 16, "size": 32}
MIN_CHANGE = 5
"""Every pair of panels in a strip differs somewhere by at least this many
8-bit levels; measured at the tiny setting: 11 at the least (the gradient
strip's base vs its boundary-only tone map), most pairs 40 or more."""
IMAGE_LINK = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


@pytest.fixture(scope="module")
def strips(ctx, tmp_path_factory):
    """All feature strips of the tiny phantom, rendered once into a temp folder."""
    out = tmp_path_factory.mktemp("gallery")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NPR_CLUSTER_CACHE", str(out / "cache"))
        return out, gallery.render_features(out, ctx, **TINY)


@pytest.mark.gl
@pytest.mark.timeout(120)
def test_every_strip_is_written_with_one_labelled_panel_per_value(strips):
    out, done = strips
    assert done, "no feature strips rendered"
    for group, panels in done.items():
        assert 2 <= len(panels) <= 4, group
        png = np.asarray(Image.open(out / f"feature_{group}.png"))
        assert png.shape == (32 + gallery.LABEL_BAND, 32 * len(panels), 3), group
        for i, (label, rgb) in enumerate(panels):
            assert label and rgb.shape == (32, 32, 3) and rgb.dtype == np.uint8
            # The picture above the band is the panel itself; the band holds text.
            np.testing.assert_array_equal(png[:32, 32 * i : 32 * (i + 1)], rgb)
            band = png[32:, 32 * i : 32 * (i + 1)]
            assert (band < 128).any(), f"{group} panel {i}: no label drawn"


@pytest.mark.gl
@pytest.mark.timeout(120)
def test_the_varied_field_changes_the_pixels_in_every_strip(strips):
    _, done = strips
    for group, panels in done.items():
        for (la, a), (lb, b) in combinations(panels, 2):
            change = int(np.abs(a.astype(np.int16) - b.astype(np.int16)).max())
            assert change >= MIN_CHANGE, f"{group}: {la!r} and {lb!r} differ by only {change}"


@pytest.mark.gl
@pytest.mark.timeout(120)
def test_background_and_tone_strips_do_what_the_fields_say(strips):
    _, done = strips
    # The corner ray misses the volume: it is the background colour itself.
    for label, rgb in done["background"]:
        colour = [float(v) for v in label.split("background ")[1].strip("[]").split(",")]
        np.testing.assert_allclose(rgb[0, 0], np.round(np.array(colour) * 255), atol=1)
    # Tone only multiplies sample colours by keys <= 1 (alphas unchanged), so
    # with it off no pixel can be darker than with the default keys.
    tone = dict(done["tone"])
    off = tone["tone off"].astype(int)
    smooth = tone["smooth (default keys)"].astype(int)
    assert (off >= smooth - 1).all()
    assert (off - smooth).max() > 20


def test_every_image_link_in_style_md_exists():
    links = IMAGE_LINK.findall(STYLE_MD.read_text())
    assert len(links) >= 13 + 6
    missing = [link for link in links if not (STYLE_MD.parent / link).is_file()]
    assert not missing, f"docs/style.md links missing images: {missing}"


def test_every_committed_feature_strip_is_shown_in_style_md():
    linked = set(IMAGE_LINK.findall(STYLE_MD.read_text()))
    strips = sorted((ROOT / "docs" / "gallery").glob("feature_*.png"))
    assert strips, "no docs/gallery/feature_*.png"
    unlinked = [p.name for p in strips if f"gallery/{p.name}" not in linked]
    assert not unlinked, f"feature strips not shown in docs/style.md: {unlinked}"
    for p in strips:
        assert p.stat().st_size < 150_000, f"{p.name} is {p.stat().st_size} bytes"


@pytest.mark.gl
@pytest.mark.timeout(120)
def test_the_committed_strips_are_the_groups_the_gallery_renders(strips):
    _, done = strips
    committed = {
        p.stem[len("feature_") :] for p in (ROOT / "docs" / "gallery").glob("feature_*.png")
    }
    assert committed == set(done)


@pytest.mark.gl
@pytest.mark.timeout(120)
def test_unknown_group_is_a_user_error(ctx, tmp_path, monkeypatch):
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(tmp_path / "cache"))
    with pytest.raises(gallery.UserError, match="unknown feature group"):
        gallery.render_features(tmp_path, ctx, groups=["nope"], **TINY)


@pytest.mark.gl
@pytest.mark.timeout(120)
def test_forehead_figure_is_each_classification_s_crop_enlarged_and_labelled(
    ctx, tmp_path, monkeypatch
):
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(tmp_path / "cache"))
    crops = gallery.render_forehead(
        TINY["source"], gallery.FEATURE_VIEW, tmp_path, ctx, brick=TINY["brick"], size=64
    )
    assert [label for label, _ in crops] == ["corners (default)", "interpolated"]
    (a, b) = (crop for _, crop in crops)
    assert a.shape == b.shape == (19, 24, 3)  # rows 0.18-0.48, columns 0.32-0.68 of 64
    # The classification is what differs: most of the crop changes (35 levels at the most here).
    assert int(np.abs(a.astype(np.int16) - b).max()) >= MIN_CHANGE
    zoom = gallery.FOREHEAD[-1]
    png = np.asarray(Image.open(tmp_path / f"forehead_{gallery.FOREHEAD[0]}.png"))
    assert png.shape == (19 * zoom + gallery.LABEL_BAND, 2 * 24 * zoom + 6, 3)
    for i, (_, crop) in enumerate(crops):
        x0 = i * (24 * zoom + 6)
        big = np.repeat(np.repeat(crop, zoom, 0), zoom, 1)
        np.testing.assert_array_equal(png[: 19 * zoom, x0 : x0 + 24 * zoom], big)
        assert (png[19 * zoom :, x0 : x0 + 24 * zoom] < 128).any(), f"panel {i}: no label"
