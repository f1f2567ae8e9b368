"""Protocol v1: packing, validation on arrival, error codes naming the problem."""

from __future__ import annotations

import msgpack
import pytest

from cluster.protocol import messages as P


def req(**header):
    return [msgpack.packb(header, use_bin_type=True)]


def error_of(frames) -> P.ProtocolError:
    with pytest.raises(P.ProtocolError) as info:
        P.parse_request(frames)
    return info.value


def test_request_round_trip_keeps_id_t_and_body():
    frames = P.make_request(P.SET_VIEW, "abc", 12.5, view={"size": [3, 4]}, patch=True)
    r = P.parse_request(frames)
    assert (r.type, r.id, r.t) == (P.SET_VIEW, "abc", 12.5)
    assert r.body == {"view": {"size": [3, 4]}, "patch": True}


def test_empty_delimiter_frame_is_skipped():
    r = P.parse_request([b"", *P.make_request(P.HELLO, 7)])
    assert (r.type, r.id) == (P.HELLO, 7)


def test_frame_defaults_and_ranges():
    r = P.parse_request(P.make_request(P.FRAME, 1))
    assert r.body == {
        "encoding": P.DEFAULT_ENCODING,
        "quality": P.DEFAULT_QUALITY,
        "render": {"quality": P.STILL, "ratio": None, "spacing": None},
    }
    e = error_of(P.make_request(P.FRAME, 1, encoding="webp"))
    assert e.code == P.E_BAD_VALUE and e.field == "encoding" and "webp" in e.message
    for q in (0, 101, 5.5, True, "high"):
        e = error_of(P.make_request(P.SUBSCRIBE, 1, quality=q))
        assert e.code == P.E_BAD_VALUE and e.field == "quality"


def test_frame_render_field():
    r = P.parse_request(P.make_request(P.FRAME, 1, render={"quality": "draft"}))
    assert r.body["render"] == {"quality": P.DRAFT, "ratio": None, "spacing": None}
    r = P.parse_request(
        P.make_request(P.FRAME, 1, render={"quality": "draft", "ratio": 0.25, "spacing": 2})
    )
    assert r.body["render"] == {"quality": P.DRAFT, "ratio": 0.25, "spacing": 2.0}
    bad = [
        ({"quality": "preview"}, P.E_BAD_VALUE, "render.quality"),
        ({"quality": 1}, P.E_BAD_VALUE, "render.quality"),
        ({"quality": "draft", "ratio": 0.3}, P.E_BAD_VALUE, "render.ratio"),
        ({"quality": "draft", "ratio": 2}, P.E_BAD_VALUE, "render.ratio"),
        ({"quality": "draft", "ratio": "half"}, P.E_BAD_VALUE, "render.ratio"),
        ({"quality": "draft", "ratio": True}, P.E_BAD_VALUE, "render.ratio"),
        ({"quality": "draft", "spacing": 0.5}, P.E_BAD_VALUE, "render.spacing"),
        ({"quality": "draft", "spacing": 9}, P.E_BAD_VALUE, "render.spacing"),
        ({"quality": "draft", "spacing": float("nan")}, P.E_BAD_VALUE, "render.spacing"),
        ({"quality": "still", "ratio": 0.5}, P.E_BAD_VALUE, "render.ratio"),
        ({"quality": "draft", "pass": 3}, P.E_BAD_VALUE, "render"),
    ]
    for render, code, field in bad:
        e = error_of(P.make_request(P.FRAME, 1, render=render))
        assert (e.code, e.field) == (code, field), render
        assert field in e.message
    e = error_of(P.make_request(P.FRAME, 1, render="draft"))
    assert (e.code, e.field) == (P.E_BAD_MESSAGE, "render")


def test_subscribe_draft_encoding():
    r = P.parse_request(P.make_request(P.SUBSCRIBE, 1, encoding="png"))
    assert r.body == {
        "encoding": "png",
        "quality": P.DEFAULT_QUALITY,
        "draft_encoding": "png",
        "draft_quality": P.DEFAULT_QUALITY,
    }
    r = P.parse_request(
        P.make_request(P.SUBSCRIBE, 1, encoding="png", draft_encoding="jpeg", draft_quality=50)
    )
    assert (r.body["draft_encoding"], r.body["draft_quality"]) == ("jpeg", 50)
    for key, value in (("draft_encoding", "gif"), ("draft_quality", 0), ("draft_quality", 1.5)):
        e = error_of(P.make_request(P.SUBSCRIBE, 1, **{key: value}))
        assert (e.code, e.field) == (P.E_BAD_VALUE, key) and key in e.message


def test_render_info_describes_the_frame():
    from cluster.protocol.quality import Quality

    info = P.render_info(Quality("draft", ratio=0.5, spacing=2.0, seed=1), (64, 48))
    assert info == {
        "quality": "draft",
        "ratio": 0.5,
        "spacing": 2.0,
        "seed": 1,
        "pass": 1,
        "passes": 1,
        "final": False,
        "size": [64, 48],
    }
    info = P.render_info(Quality("still", seed=3, pass_index=3, passes=3), (64, 48))
    assert info["final"] and (info["pass"], info["passes"]) == (3, 3)


@pytest.mark.parametrize(
    "frames, code, field",
    [
        ([b"\xc1\xc1"], P.E_BAD_MESSAGE, None),  # 0xc1 is never valid msgpack
        ([msgpack.packb([1, 2])], P.E_BAD_MESSAGE, None),  # not a map
        (req(id=1), P.E_BAD_MESSAGE, "type"),
        (req(type="explode", id=1), P.E_UNKNOWN_REQUEST, "type"),
        (req(type="hello", id=[1]), P.E_BAD_MESSAGE, "id"),
        (req(type="hello", id="x" * 500), P.E_BAD_MESSAGE, "id"),
        (req(type="hello", id=1, v=99), P.E_VERSION, None),
        (req(type="hello", id=1, t="now"), P.E_BAD_MESSAGE, "t"),
        (req(type="hello", id=1, t=float("nan")), P.E_BAD_MESSAGE, "t"),
        (req(type="set_view", id=1), P.E_BAD_MESSAGE, "view"),
        (req(type="set_view", id=1, view={}, patch="yes"), P.E_BAD_MESSAGE, "patch"),
        (req(type="set_style", id=1, style=3), P.E_BAD_MESSAGE, "style"),
        (req(type="set_style", id=1, style="tone"), P.E_BAD_STYLE, "style"),
        ([*req(type="hello"), b"extra"], P.E_BAD_MESSAGE, None),
        ([], P.E_BAD_MESSAGE, None),
    ],
)
def test_bad_requests_name_the_problem(frames, code, field):
    e = error_of(frames)
    assert e.code == code and e.code in P.ERROR_CODES
    assert e.field == field
    assert e.message


def test_oversized_header_is_refused():
    e = error_of([b"\x80" + b" " * (P.MAX_HEADER_BYTES + 1)])
    assert e.code == P.E_BAD_MESSAGE and "bytes" in e.message


def test_request_id_of_invalid_request():
    assert P.request_id_of(req(type="explode", id=42)) == 42
    assert P.request_id_of([b"\xc1"]) is None


def test_preset_string_style_is_accepted():
    r = P.parse_request(P.make_request(P.SET_STYLE, 1, style="preset:tone"))
    assert r.body == {"style": "preset:tone", "patch": False}


def test_frame_reply_round_trip():
    frames = P.make_frame(
        {"id": 3, "version": 9, "width": 2, "height": 1, "encoding": "raw"}, b"\x01" * 6
    )
    header, pixels = P.parse_reply(frames)
    assert header["type"] == P.FRAME and header["bytes"] == 6 and pixels == b"\x01" * 6


def test_replies_are_validated_on_arrival():
    with pytest.raises(P.ProtocolError):
        P.parse_reply(P.make_reply("surprise", 1))
    with pytest.raises(P.ProtocolError, match="lacks"):
        P.parse_reply(P.make_frame({"id": 1, "width": 1, "height": 1, "encoding": "raw"}, b"x"))
    with pytest.raises(P.ProtocolError, match="frames"):
        P.parse_reply([*P.make_reply(P.OK, 1), b"stray"])
    header, pixels = P.parse_reply(P.make_error(5, P.E_BAD_VIEW, "eye must differ", "view"))
    assert header["code"] == P.E_BAD_VIEW and header["field"] == "view" and pixels is None
