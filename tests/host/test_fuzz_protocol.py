"""Pure-protocol fuzz (no service): parse_request and the host state never crash.

Thousands of hostile messages (see ``testkit/fuzz.py``) go through
``protocol.parse_request`` and, when they parse, through ``State`` exactly as
the host applies them. The only outcomes allowed are a parsed request, a
``ProtocolError`` with a known code and a short message, or a ``StateError``
naming ``view``/``style``; anything else (RecursionError, TypeError,
KeyError, ...) is a bug that would take the host down.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cluster.host.state import State, StateError
from cluster.protocol import messages as P
from cluster.style import Style, View
from testkit.fuzz import KINDS, messages, nested, rand_message

pytestmark = pytest.mark.timeout(180)

IDS = st.one_of(st.integers(0, 10**6), st.text(max_size=5), st.none(), st.floats(), st.binary())


def apply(state: State, frames: list[bytes]) -> str:
    """What the host would answer: a reply kind or an error code."""
    try:
        req = P.parse_request(frames)
    except P.ProtocolError as exc:
        assert exc.code in P.ERROR_CODES, exc.code
        assert exc.message and len(exc.message) < 400, exc.message[:500]
        assert P.request_id_of(frames) is None or isinstance(P.request_id_of(frames), int | str)
        return exc.code
    assert req.type in P.REQUEST_TYPES
    if req.type in (P.SET_VIEW, P.SET_STYLE):
        try:
            if req.type == P.SET_VIEW:
                state.set_view(req.body["view"], req.body["patch"])
            else:
                state.set_style(req.body["style"], req.body["patch"])
        except StateError as exc:
            assert exc.what in ("view", "style")
            assert len(str(exc)) < 400, str(exc)[:500]
            return "bad_" + exc.what
        state.snapshot()
        return "ok"
    return req.type


@settings(
    max_examples=100,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(batch=st.lists(messages(IDS), min_size=10, max_size=10))
def test_parse_and_apply_never_crash(batch):
    state = State(Style(), View())
    for frames in batch:
        apply(state, frames)
    # Whatever was accepted is a valid state that validates again.
    View.from_dict(state.snapshot().view)
    Style.from_dict(state.snapshot().style)


def test_depth_and_size_caps_are_enforced_before_validation():
    state = State(Style(), View())
    for depth in (11, 40, 2000, 100_000):
        assert apply(state, [nested(depth)]) in (P.E_BAD_MESSAGE, "bad_style")
    e = pytest.raises(P.ProtocolError, P.parse_request, [nested(40)]).value
    assert "nested deeper" in e.message
    wide = P.pack({"type": "hello", "id": 1, "x": [0] * (P.MAX_NODES + 1)})
    e = pytest.raises(P.ProtocolError, P.parse_request, [wide]).value
    assert "items" in e.message
    # A full style (8 sets of 256 control points) is well inside both caps.
    full = {"sets": [{"transfer": {"points": [[i, 1, 1, 1, 0.5] for i in range(256)]}}] * 8}
    r = P.parse_request(P.make_request(P.SET_STYLE, 1, style=full))
    assert r.body["style"] is not None


def test_error_messages_quote_at_most_a_short_excerpt():
    huge = "x" * 100_000
    for header in (
        {"type": huge, "id": 1},
        {"type": "hello", "id": 1, "t": huge},
        {"type": "frame", "id": 1, "encoding": huge},
        {"type": "hello", "id": 1, "v": huge},
        {"type": "set_style", "id": 1, "style": "preset:" + huge},
    ):
        e = pytest.raises(P.ProtocolError, P.parse_request, [P.pack(header)]).value
        assert len(e.message) < 300, header.keys()


def test_control_point_and_set_caps_come_from_cluster_style():
    state = State(Style(), View())
    too_many = {"sets": [{"transfer": {"points": [[i, 1, 1, 1, 1] for i in range(257)]}}]}
    with pytest.raises(StateError, match="at most 256"):
        state.set_style(too_many)
    with pytest.raises(StateError, match="at most 8"):
        state.set_style({"sets": [{}] * 9})
    with pytest.raises(StateError, match="4096"):
        state.set_view({"size": [4097, 16]})
    for bad in (float("nan"), float("inf")):
        with pytest.raises(StateError, match="finite"):
            state.set_view({"eye": [bad, 0, 3]})


@settings(max_examples=10, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), kinds=st.lists(st.integers(0, KINDS - 1), min_size=1000))
def test_many_fast_messages(seed, kinds):
    """10,000+ messages from the fast generator (the one the service fuzz uses)."""
    import random

    rng = random.Random(seed)
    state = State(Style(), View())
    seen = set()
    for seq, kind in enumerate(kinds):
        seen.add(apply(state, rand_message(rng, kind, seq)))
    assert len(seen) > 1
