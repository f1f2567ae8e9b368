"""The session document: round trips, validation naming the field, the volume identity,
what fits another volume, and ``serve --state`` files of both formats."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cluster.host import persist
from cluster.service.local import VOLUME, phantom_meta
from cluster.service.options import volume_info
from cluster.style import Style, View
from cluster.style.session import FORMAT, Session, SessionError, VolumeId, fit, volume_id


def test_round_trip_and_defaults(tmp_path):
    meta = phantom_meta()
    view = View(eye=(1.0, 2.0, 2.5), size=(40, 30), clip=((1.0, 0.0, 0.0, 0.1),), time=3)
    style = Style.from_dict({"passes": 2, "background": [0.2, 0.3, 0.4]})
    session = Session(view, style, VolumeId.of(meta), time=3)
    doc = session.to_dict()
    assert doc["format"] == FORMAT and doc["version"] == 1 and doc["time"] == 3
    assert doc["volume"]["shape_zyx"] == [24, 24, 24]
    assert Session.from_dict(doc) == session
    session.to_json(tmp_path / "s.json")
    assert Session.from_json(tmp_path / "s.json") == session
    # the document's time is the view's step (a session giving only one of them)
    only = Session.from_dict({"format": FORMAT, "version": 1, "time": 4})
    assert only.view.time == 4 and only.time == 4
    bare = Session.from_dict({"format": FORMAT, "version": 1})
    assert bare == Session() and "volume" not in bare.to_dict() and "time" not in bare.to_dict()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "npr-cluster-state"}, "format must be 'npr-cluster-session'"),
        ({"version": 2}, "version must be 1"),
        ({"extra": 1}, "unknown field extra"),
        ({"time": -1}, "time must be in [0, "),
        ({"time": 1.5}, "time must be an integer"),
        ({"time": 2, "view": {"time": 1}}, "time 2 differs from view.time 1"),
        ({"view": {"size": [5000, 10]}}, "view: size[0] must be in [1, 4096], got 5000"),
        ({"style": {"sets": [{"silhouette": {"width": 1.7}}]}}, "style: sets[0].silhouette.width"),
        ({"volume": {"name": "x"}}, "volume.id is missing"),
        ({"volume": {"id": "a", "shape_zyx": [1, 2]}}, "volume.shape_zyx must have 3 items"),
        ({"volume": {"id": "a", "world_size_xyz": [1, 0, 1]}}, "world_size_xyz must be positive"),
    ],
)
def test_validation_names_the_field(change, message):
    doc = {"format": FORMAT, "version": 1, **change}
    with pytest.raises(SessionError) as err:
        Session.from_dict(doc)
    assert message in str(err.value)


def test_not_a_session():
    with pytest.raises(SessionError, match="must be a JSON object"):
        Session.from_dict([1])
    with pytest.raises(SessionError, match="format must be"):
        Session.from_dict(Style().to_dict())  # a style file is not a session
    with pytest.raises(SessionError, match="not valid JSON"):
        Session.from_text("{ nope")


def test_volume_id_is_the_same_from_meta_and_hello_and_tells_volumes_apart():
    meta = phantom_meta()
    info = volume_info(meta, VOLUME)
    assert info["id"] == volume_id(meta) == VolumeId.of(info).id
    assert info["source"] == VOLUME
    other = dict(info, value_range=[0.0, 3501.0])
    assert volume_id(other) != info["id"]


def test_fit_loads_what_fits_on_another_volume():
    here = VolumeId("aaaa", "phantom", "", (24, 24, 24), (1.0, 1.0, 1.0))
    same_box = VolumeId("bbbb", "other", "", (24, 24, 24), (1.0, 1.0, 1.0))
    flat = VolumeId("cccc", "flat", "", (12, 24, 24), (1.0, 1.0, 0.5))
    view = View(eye=(2.0, 0.0, 1.0), size=(64, 48), clip=((0.0, 1.0, 0.0, 0.1),))
    style = Style.from_dict({"passes": 1})
    shown = View(eye=(0.0, 3.0, 0.5))
    for volume in (None, here):
        fitted = fit(Session(view, style, volume), here, shown, Style())
        assert (fitted.view, fitted.style, fitted.note) == (view, style, "")
    fitted = fit(Session(view, style, same_box), here, shown, Style())
    assert fitted.view == view and "loaded it all" in fitted.note
    fitted = fit(Session(view, style, flat), here, shown, Style())
    assert fitted.style == style and fitted.view == View(eye=(0.0, 3.0, 0.5), size=(64, 48))
    assert "'flat' (24x24x12)" in fitted.note and "kept the camera and clip planes" in fitted.note


def test_state_files_are_sessions_and_old_ones_still_read(tmp_path):
    path = tmp_path / "state.json"
    meta = phantom_meta()
    here = VolumeId.of(meta)
    view = View(eye=(1.0, 1.0, 2.0), size=(20, 18))
    persist.save(path, view.to_dict(), Style().to_dict(), here)
    assert Session.from_json(path) == Session(view, Style(), here)  # render --session reads it
    assert persist.restore(path, print, here, (View(), Style())) == (view, Style())
    old = {"format": "npr-cluster-state", "version": 1, "view": view.to_dict()}
    path.write_text(json.dumps(old))
    assert persist.load(path) == Session(view, Style())
    # A state file of another volume with another box: the style, not the camera.
    elsewhere = VolumeId("0000", "knee", "", (10, 20, 20), (1.0, 1.0, 0.5))
    persist.save(path, view.to_dict(), Style(passes=5).to_dict(), elsewhere)
    warnings: list[str] = []
    restored = persist.restore(path, warnings.append, here, (View(), Style()))
    assert restored == (View(size=(20, 18)), Style(passes=5))
    assert len(warnings) == 1 and "'knee'" in warnings[0] and Path(path).exists()
