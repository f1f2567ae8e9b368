"""The host's per-peer output (cluster/host/outbox.py) with a recording send."""

from __future__ import annotations

from cluster.host.front import FULL, GONE, SENT
from cluster.host.outbox import MAX_CONTROL, Outbox, Subscription
from cluster.protocol import messages as P


class Wire:
    """A send() that records messages and answers a scripted outcome per peer."""

    def __init__(self) -> None:
        self.sent: list[tuple[bytes, list]] = []
        self.outcome: dict[bytes, str] = {}

    def __call__(self, identity: bytes, frames: list) -> str:
        outcome = self.outcome.get(identity, SENT)
        if outcome == SENT:
            self.sent.append((identity, frames))
        return outcome


def test_over_the_limit_a_passive_peer_goes_before_any_subscriber():
    wire = Wire()
    box = Outbox(wire, max_peers=3)
    box.peer(b"a").subscription = Subscription(7, "raw", 85)
    box.peer(b"b")
    box.peer(b"c")
    box.peer(b"d")  # a is least recently seen, but subscribes: b goes
    assert list(box.peers) == [b"a", b"c", b"d"]
    assert wire.sent == [] and box.evicted_subscribers == 0


def test_when_all_subscribe_the_evicted_one_is_told_with_its_subscription_id():
    wire = Wire()
    box = Outbox(wire, max_peers=2)
    box.peer(b"a").subscription = Subscription(7, "raw", 85)
    box.peer(b"b").subscription = Subscription("s", "jpeg", 85)
    box.reply(box.peer(b"a"), [b"x" * 10])  # a is now the most recent
    box.peer(b"c")
    assert list(box.peers) == [b"a", b"c"]
    assert box.evicted_subscribers == 1
    ((identity, frames),) = wire.sent
    header, _ = P.parse_reply(frames)
    assert identity == b"b" and header["type"] == P.ERROR and header["code"] == P.E_EVICTED
    assert header["id"] == "s" and "subscribe again" in header["message"]
    assert box.queued_bytes == 10  # a's queued reply is still accounted


def test_replies_are_bounded_and_flushed_in_order():
    wire = Wire()
    box = Outbox(wire)
    peer = box.peer(b"p")
    wire.outcome[b"p"] = FULL
    for i in range(MAX_CONTROL + 5):
        box.reply(peer, [str(i).encode()])
    box.flush_all()
    assert wire.sent == [] and box.dropped_replies == 5 and len(peer.control) == MAX_CONTROL
    assert box.push(peer, [b"frame1"]) is False and box.push(peer, [b"frame2"]) is True
    wire.outcome[b"p"] = SENT
    box.flush_all()
    got = [frames[0] for _, frames in wire.sent]
    assert got[0] == b"5" and got[-2] == str(MAX_CONTROL + 4).encode() and got[-1] == b"frame2"
    assert box.queued_bytes == 0 and not box.pending


def test_a_peer_that_is_gone_is_forgotten_with_its_queue():
    wire = Wire()
    box = Outbox(wire)
    peer = box.peer(b"p")
    box.reply(peer, [b"1234"])
    wire.outcome[b"p"] = GONE
    box.flush_all()
    assert b"p" not in box.peers and box.queued_bytes == 0
