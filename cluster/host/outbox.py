"""Per-peer output of the host: queued replies, the one pushed frame, flushing.

Replies (answers to requests, including requested frames) queue per peer,
bounded per peer and over all peers; a subscriber's pushed frame is one slot
that a newer frame replaces (latest wins). :meth:`Outbox.flush_all` sends
what each peer's socket queue takes now and never blocks.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from cluster.host.front import FULL, GONE
from cluster.protocol import messages as P

#: Replies (not pushed frames) queued for a peer that does not read fast
#: enough: at most this many messages and bytes per peer, and bytes over all
#: peers; beyond that the oldest go (counted in ``dropped_replies``). A client
#: may pipeline up to ZeroMQ's receive queue (RCVHWM) of requests and still
#: get every reply.
MAX_CONTROL = 1024
MAX_CONTROL_BYTES = 16 << 20
MAX_QUEUED_BYTES = 256 << 20
#: Peers remembered (for error broadcasts). Over the limit the least recently
#: seen peer without a subscription is forgotten; only when every peer
#: subscribes does the least recently seen subscriber go, told so first
#: (``evicted`` error with its subscription's id).
MAX_PEERS = 1024

#: ``send(identity, frames)`` -> SENT, FULL or GONE (``cluster.host.front.Front.send``).
Send = Callable[[bytes, list[Any]], str]


def _size(frames: list[Any]) -> int:
    return sum(len(f) for f in frames)


@dataclass
class Subscription:
    """A subscriber's encodings (stills; drafts) and the newest frame it was sent.

    ``(sent_version, sent_rank)`` orders frames: rank 0 = a draft, k = still pass k.
    """

    id: Any
    encoding: str
    quality: int
    sent_version: int = -1
    draft_encoding: str | None = None
    draft_quality: int | str | None = None  # str: "auto", the quality by the draft's pixels
    sent_rank: int = -1


@dataclass
class Peer:
    identity: bytes
    control: deque[list[Any]] = field(default_factory=deque)
    control_bytes: int = 0
    frame: list[Any] | None = None  # the one undelivered pushed frame
    subscription: Subscription | None = None

    @property
    def pending(self) -> bool:
        return bool(self.control) or self.frame is not None


class Outbox:
    """Every peer the host has heard from, least recently seen first."""

    def __init__(self, send: Send, max_peers: int = MAX_PEERS) -> None:
        self.send = send
        self.max_peers = max_peers
        self.peers: OrderedDict[bytes, Peer] = OrderedDict()
        self.queued_bytes = 0
        self.dropped_replies = 0
        self.evicted_subscribers = 0

    def __iter__(self) -> Iterator[Peer]:
        return iter(list(self.peers.values()))

    def __len__(self) -> int:
        return len(self.peers)

    @property
    def pending(self) -> bool:
        return any(p.pending for p in self.peers.values())

    def subscribers(self) -> list[Peer]:
        return [p for p in self.peers.values() if p.subscription is not None]

    def peer(self, identity: bytes) -> Peer:
        """The peer of ``identity``, now the most recently seen (new if unknown)."""
        peer = self.peers.get(identity)
        if peer is None:
            peer = self.peers[identity] = Peer(identity)
            while len(self.peers) > self.max_peers:
                self._evict(peer)
        else:
            self.peers.move_to_end(identity)
        return peer

    def _evict(self, keep: Peer) -> None:
        """Forget one peer other than ``keep``: a passive one if there is one."""
        others = [p for p in self.peers.values() if p is not keep]
        victim = next((p for p in others if p.subscription is None), None)
        if victim is None:
            victim = others[0]
            assert victim.subscription is not None
            message = (
                f"too many clients ({self.max_peers}): the host dropped this subscription, "
                "the least recently active; subscribe again to resume"
            )
            self.send(victim.identity, P.make_error(victim.subscription.id, P.E_EVICTED, message))
            self.evicted_subscribers += 1
        self.forget(victim)

    def reply(self, peer: Peer, frames: list[Any]) -> None:
        """Queue a reply for ``peer``; bounded per peer and over all peers.

        The newest reply always stays within the per-peer bound, so one frame
        larger than it (a 4096 x 4096 capture) still goes out.
        """
        size = _size(frames)
        peer.control.append(frames)
        peer.control_bytes += size
        self.queued_bytes += size
        while len(peer.control) > 1 and (
            len(peer.control) > MAX_CONTROL or peer.control_bytes > MAX_CONTROL_BYTES
        ):
            self._drop_oldest(peer)
        while self.queued_bytes > MAX_QUEUED_BYTES:
            self._drop_oldest(max(self.peers.values(), key=lambda p: p.control_bytes))

    def push(self, peer: Peer, frames: list[Any]) -> bool:
        """Make ``frames`` the peer's pushed frame; True if it replaced an undelivered one."""
        replaced = peer.frame is not None
        peer.frame = frames
        return replaced

    def broadcast(self, frames: list[Any]) -> None:
        """Send ``frames`` to every peer now, past the queues (errors on the way out)."""
        for identity in list(self.peers):
            self.send(identity, frames)

    def _drop_oldest(self, peer: Peer) -> None:
        size = _size(peer.control.popleft())
        peer.control_bytes -= size
        self.queued_bytes -= size
        self.dropped_replies += 1

    def flush_all(self) -> None:
        for peer in list(self.peers.values()):
            if peer.pending:
                self.flush(peer)

    def flush(self, peer: Peer) -> None:
        while peer.control:
            outcome = self.send(peer.identity, peer.control[0])
            if outcome == FULL:
                return
            if outcome == GONE:
                self.forget(peer)
                return
            size = _size(peer.control.popleft())
            peer.control_bytes -= size
            self.queued_bytes -= size
        if peer.frame is not None:
            outcome = self.send(peer.identity, peer.frame)
            if outcome == GONE:
                self.forget(peer)
            elif outcome != FULL:
                peer.frame = None

    def forget(self, peer: Peer) -> None:
        self.queued_bytes -= peer.control_bytes
        peer.control.clear()
        peer.control_bytes = 0
        self.peers.pop(peer.identity, None)
