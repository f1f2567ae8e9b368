"""The host loop (rank 0): requests in, one broadcast per frame, frames out.

::

    loop:  poll front (timeout; short while work is pending) --> drain ALL requests
           apply updates to State (validated; each bumps the version)
           a frame is due (frame request, or a subscriber behind the version)?
               broadcast view+style -> workers render/compose -> gather -> reports
               over background, encode once per (encoding, quality), deliver
           flush per-peer outboxes (never blocks; latest frame wins)
           check workers' error channel

Draining before rendering is the coalescing: a burst of updates costs one
frame at the newest version. Nothing here blocks on a slow client.
"""

from __future__ import annotations

import signal
import sys
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mpi4py import MPI

from cluster import __version__
from cluster.host import protocol as P
from cluster.host.encode import encode, to_rgb8
from cluster.host.front import FULL, GONE, Front
from cluster.host.state import Snapshot, State, StateError
from cluster.host.stats import FrameLog, FrameWindow, aggregate
from cluster.service import mpi as wire

#: Host poll timeout when idle, and while output or work is pending (seconds).
IDLE_POLL_S = 0.1
BUSY_POLL_S = 0.005
#: Replies (not pushed frames) queued for a peer that does not read fast
#: enough: at most this many messages and bytes per peer, and bytes over all
#: peers; beyond that the oldest go (counted in ``stats.dropped_replies``).
#: A client may pipeline up to ZeroMQ's receive queue (RCVHWM) of requests
#: and still get every reply.
MAX_CONTROL = 1024
MAX_CONTROL_BYTES = 16 << 20
MAX_QUEUED_BYTES = 256 << 20
#: Peers remembered (for error broadcasts); least recently seen are forgotten.
MAX_PEERS = 1024
#: Longest wait for the workers' per-frame reports after the gather.
REPORT_TIMEOUT_S = 30.0
#: Longest wait for the workers to take the shutdown broadcast.
SHUTDOWN_TIMEOUT_S = 10.0


@dataclass
class Subscription:
    id: Any
    encoding: str
    quality: int
    sent_version: int = -1


@dataclass
class Peer:
    identity: bytes
    control: deque = field(default_factory=deque)
    control_bytes: int = 0
    frame: list[Any] | None = None  # the one undelivered pushed frame
    subscription: Subscription | None = None

    @property
    def pending(self) -> bool:
        return bool(self.control) or self.frame is not None


@dataclass
class CachedFrame:
    """The last rendered frame: RGB8 plus encodings made so far."""

    snapshot: Snapshot
    seq: int
    rgb: np.ndarray
    breakdown: dict[str, dict[str, float]]
    encoded: dict[tuple[str, int], bytes] = field(default_factory=dict)
    encode_s: float = 0.0
    logged: bool = False


class WorkerFailure(Exception):
    """A worker reported an error; the service must go down."""


class WorkerStartError(WorkerFailure):
    """Workers could not load their bricks because of bad input (exit status 2)."""


def _size(frames: list[Any]) -> int:
    return sum(len(f) for f in frames)


class HostService:
    """Rank 0 of ``npr-cluster serve``."""

    def __init__(
        self,
        world: MPI.Comm,
        front: Front,
        state: State,
        info: dict[str, Any],
        strategy: str,
        log: FrameLog,
        persist: Callable[[State], None] | None = None,
    ) -> None:
        self.world = world
        self.persist = persist
        self.saved_version = state.version
        self.watchdog: Any = None
        self.queued_bytes = 0
        self.dropped_replies = 0
        self.internal_errors = 0
        self.worker_processes: dict[int, tuple[str, int]] = {}
        self.front = front
        self.state = state
        self.info = info
        self.strategy = strategy
        self.log = log
        self.worker_ranks = list(range(1, world.Get_size()))
        self.peers: OrderedDict[bytes, Peer] = OrderedDict()
        self.frame_requests: list[tuple[bytes, P.Request]] = []
        self.window = FrameWindow()
        self.cache: CachedFrame | None = None
        self.seq = 0
        self._sent_style_version: Any = None  # workers hold the style of this version
        self.dropped = 0
        self.last_send_s = 0.0
        self.last_update: tuple[int, bytes, Any] | None = None  # (version, identity, t)
        self.stop_reason: str | None = None
        self.started = time.time()

    # ------------------------------------------------------------ lifecycle

    def install_signals(self) -> None:
        def handle(signum: int, frame: Any) -> None:
            self.stop_reason = signal.Signals(signum).name

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, handle)

    def wait_ready(self, timeout: float | None = None) -> None:
        """Wait for every worker to load its brick; WorkerFailure if one could not."""
        got = wire.collect_objects(self.world, self.worker_ranks, wire.TAG_READY, timeout=timeout)
        self.worker_processes = {
            rank: (str(r["host"]), int(r["pid"])) for rank, r in got.items() if "pid" in r
        }
        failed = [r for _, r in sorted(got.items()) if r.get("error")]
        if failed and all(r.get("user") for r in failed):
            # Bad input (a damaged prepared file): one line, exit status 2.
            raise WorkerStartError("; ".join(dict.fromkeys(r["error"] for r in failed)))
        if failed:
            raise WorkerFailure("; ".join(f"worker failed to start: {r['error']}" for r in failed))

    def run(self) -> int:
        """Serve until a signal or a worker failure; returns the exit status."""
        status = 0
        try:
            while self.stop_reason is None:
                self.step()
        except WorkerFailure as exc:
            status = 1
            self._fail(str(exc))
        else:
            self._goodbye(P.E_SHUTDOWN, f"service stopping ({self.stop_reason})")
        self.shutdown_workers(status)
        return status

    def shutdown_workers(self, status: int = 0) -> None:
        """Tell the workers to exit with ``status``; abort the job if they do not listen."""
        try:
            wire.bcast_command(
                self.world, {"cmd": wire.CMD_SHUTDOWN, "status": status}, timeout=SHUTDOWN_TIMEOUT_S
            )
        except TimeoutError:
            print(
                f"npr-cluster serve: workers did not take the shutdown within "
                f"{SHUTDOWN_TIMEOUT_S:g} s; aborting the job",
                file=sys.stderr,
                flush=True,
            )
            self.world.Abort(1)

    def _fail(self, message: str) -> None:
        print(f"npr-cluster serve: {message}", file=sys.stderr, flush=True)
        self.log.write({"event": "error", "time": time.time(), "message": message})
        self._goodbye(P.E_WORKER, message)

    def _goodbye(self, code: str, message: str) -> None:
        frames = P.make_error(None, code, message)
        for identity in list(self.peers):
            self.front.send(identity, frames)

    # ------------------------------------------------------------ one step

    def step(self) -> None:
        busy = bool(self.frame_requests) or any(p.pending for p in self.peers.values())
        if self.front.poll(BUSY_POLL_S if busy else IDLE_POLL_S):
            for identity, frames in self.front.receive_all():
                self.handle(identity, frames)
            self._save_state()  # accepted changes are on disk before their replies go out
            self._flush_all()  # replies go out before a (slow) render starts
        self._check_worker_errors()
        if self._frame_due():
            self._deliver()
        self._flush_all()

    def _check_worker_errors(self) -> None:
        ok, obj, source = wire.poll_object(self.world, MPI.ANY_SOURCE, wire.TAG_ERROR)
        if ok:
            raise WorkerFailure(str(obj.get("error") or f"worker rank {source} failed"))

    # ------------------------------------------------------------ requests

    def _peer(self, identity: bytes) -> Peer:
        peer = self.peers.get(identity)
        if peer is None:
            peer = self.peers[identity] = Peer(identity)
            while len(self.peers) > MAX_PEERS:
                self._forget(next(iter(self.peers.values())))
        else:
            self.peers.move_to_end(identity)
        return peer

    def _save_state(self) -> None:
        if self.persist is None or self.state.version == self.saved_version:
            return
        self.saved_version = self.state.version
        try:
            self.persist(self.state)
        except (OSError, ValueError) as exc:
            print(f"npr-cluster serve: warning: cannot save --state: {exc}", file=sys.stderr)

    def _reply(self, peer: Peer, frames: list[Any]) -> None:
        """Queue a reply for ``peer``; bounded per peer and over all peers."""
        size = _size(frames)
        peer.control.append(frames)
        peer.control_bytes += size
        self.queued_bytes += size
        while len(peer.control) > MAX_CONTROL or peer.control_bytes > MAX_CONTROL_BYTES:
            self._drop_oldest(peer)
        while self.queued_bytes > MAX_QUEUED_BYTES:
            self._drop_oldest(max(self.peers.values(), key=lambda p: p.control_bytes))

    def _drop_oldest(self, peer: Peer) -> None:
        size = _size(peer.control.popleft())
        peer.control_bytes -= size
        self.queued_bytes -= size
        self.dropped_replies += 1

    def handle(self, identity: bytes, frames: list[bytes]) -> None:
        """One request; whatever goes wrong, the peer gets an error and the host goes on."""
        peer = self._peer(identity)
        try:
            self._handle(peer, identity, frames)
        except Exception as exc:  # noqa: BLE001 - a host bug must not stop the service
            self.internal_errors += 1
            text = f"{type(exc).__name__}: {exc}"[:200]
            print(f"npr-cluster serve: request failed on the host: {text}", file=sys.stderr)
            rid = P.request_id_of(frames)
            message = f"request failed on the host: {text}"
            self._reply(peer, P.make_error(rid, P.E_INTERNAL, message))

    def _handle(self, peer: Peer, identity: bytes, frames: list[bytes]) -> None:
        try:
            req = P.parse_request(frames)
        except P.ProtocolError as exc:
            rid = P.request_id_of(frames)
            self._reply(peer, P.make_error(rid, exc.code, exc.message, exc.field))
            return
        kind = req.type
        if kind == P.HELLO:
            self._reply(peer, self._hello(req))
        elif kind in (P.SET_VIEW, P.SET_STYLE):
            self._update(peer, req)
        elif kind == P.FRAME:
            self.frame_requests.append((identity, req))
        elif kind == P.SUBSCRIBE:
            peer.subscription = Subscription(req.id, req.body["encoding"], req.body["quality"])
            self._reply(
                peer, P.make_reply(P.OK, req.id, version=self.state.version, subscribed=True)
            )
        elif kind == P.UNSUBSCRIBE:
            peer.subscription = None
            peer.frame = None
            self._reply(
                peer, P.make_reply(P.OK, req.id, version=self.state.version, subscribed=False)
            )
        elif kind == P.STATS:
            self._reply(peer, P.make_reply(P.STATS, req.id, **self.stats()))

    def _hello(self, req: P.Request) -> list[bytes]:
        return P.make_reply(
            P.HELLO,
            req.id,
            protocol=P.PROTOCOL_VERSION,
            server=f"npr-cluster {__version__}",
            workers=len(self.worker_ranks),
            strategy=self.strategy,
            volume=self.info,
            view=self.state.view.to_dict(),
            style=self.state.style.to_dict(),
            version=self.state.version,
            encodings=list(P.ENCODINGS),
        )

    def _update(self, peer: Peer, req: P.Request) -> None:
        try:
            if req.type == P.SET_VIEW:
                doc = self.state.set_view(req.body["view"], req.body["patch"])
                extra = {"view": doc}
            else:
                doc = self.state.set_style(req.body["style"], req.body["patch"])
                extra = {"style": doc}
        except StateError as exc:
            code = P.E_BAD_VIEW if exc.what == "view" else P.E_BAD_STYLE
            self._reply(peer, P.make_error(req.id, code, str(exc), exc.what))
            return
        self.last_update = (self.state.version, peer.identity, req.t)
        self._reply(peer, P.make_reply(P.OK, req.id, version=self.state.version, **extra))

    def stats(self) -> dict[str, Any]:
        subs = sum(1 for p in self.peers.values() if p.subscription is not None)
        return {
            "fps": self.window.fps(),
            "frames": self.window.count,
            "dropped": self.dropped,
            "dropped_replies": self.dropped_replies,
            "internal_errors": self.internal_errors,
            "queued_bytes": self.queued_bytes,
            "version": self.state.version,
            "subscribers": subs,
            "clients": len(self.peers),
            "workers": len(self.worker_ranks),
            "strategy": self.strategy,
            "last": self.window.last,
            "mean": self.window.mean(),
            "uptime": time.time() - self.started,
        }

    # ------------------------------------------------------------ frames

    def _stale_subscribers(self) -> list[Peer]:
        v = self.state.version
        return [
            p for p in self.peers.values() if p.subscription and p.subscription.sent_version < v
        ]

    def _frame_due(self) -> bool:
        return bool(self.frame_requests) or bool(self._stale_subscribers())

    def _deliver(self) -> None:
        if self.cache is None or self.cache.snapshot.version != self.state.version:
            self.cache = self.render(self.state.snapshot())
        cache = self.cache
        t0 = time.perf_counter()
        for identity, req in self.frame_requests:
            peer = self._peer(identity)
            frames = self._frame_message(cache, req.id, req.body["encoding"], req.body["quality"])
            if req.t is not None:
                frames[0] = self._with_t(frames, req.t)
            self._reply(peer, frames)
        self.frame_requests = []
        for peer in self._stale_subscribers():
            sub = peer.subscription
            assert sub is not None
            frames = self._frame_message(cache, sub.id, sub.encoding, sub.quality)
            lu = self.last_update
            if lu is not None and lu[0] == cache.snapshot.version and lu[1] == peer.identity:
                if lu[2] is not None:
                    frames[0] = self._with_t(frames, lu[2])
            if peer.frame is not None:
                self.dropped += 1  # the older undelivered frame is stale now
            peer.frame = frames
            sub.sent_version = cache.snapshot.version
        self._flush_all()
        self.last_send_s = time.perf_counter() - t0
        if not cache.logged:  # one line per rendered frame, at its first delivery
            cache.logged = True
            self._log_frame(cache)

    @staticmethod
    def _with_t(frames: list[Any], t: Any) -> bytes:
        header = P.unpack(frames[0])
        header["t"] = t
        return P.pack(header)

    def _frame_message(self, cache: CachedFrame, rid: Any, encoding: str, quality: int) -> list:
        key = (encoding, quality if encoding == "jpeg" else 0)
        data = cache.encoded.get(key)
        if data is None:
            t0 = time.perf_counter()
            data = encode(cache.rgb, encoding, quality)
            cache.encode_s += time.perf_counter() - t0
            cache.encoded[key] = data
        h, w = cache.rgb.shape[:2]
        breakdown = dict(cache.breakdown)
        breakdown["encode"] = {"max": cache.encode_s, "mean": cache.encode_s}
        header = {
            "id": rid,
            "version": cache.snapshot.version,
            "seq": cache.seq,
            "encoding": encoding,
            "width": w,
            "height": h,
            "shape": [h, w, 3],
            "dtype": "uint8",
            "host_time": time.time(),
            "fps": self.window.fps(),
            "stats": breakdown,
        }
        if encoding == "jpeg":
            header["quality"] = quality
        return P.make_frame(header, data)

    def render(self, snap: Snapshot) -> CachedFrame:
        """One frame of ``snap`` from the workers, as RGB8 (not yet encoded)."""
        from cluster.compositing import gather

        self.seq += 1
        t0 = time.perf_counter()
        if self.watchdog is not None:
            self.watchdog.frame_started()
        command = {
            "cmd": wire.CMD_FRAME,
            "seq": self.seq,
            "version": snap.version,
            "style_version": snap.style_version,
            "view": snap.view,
        }
        if snap.style_version != self._sent_style_version:
            # Workers keep the last style; send it only when it changed, so a
            # frame command is one small broadcast.
            command["style"] = snap.style
        wire.bcast_command(self.world, command)
        self._sent_style_version = snap.style_version
        image = gather(self.world, None, 0)
        reports = wire.collect_objects(
            self.world, self.worker_ranks, wire.TAG_REPORT, timeout=REPORT_TIMEOUT_S
        )
        if self.watchdog is not None:
            self.watchdog.frame_done()
        errors = [r["error"] for _, r in sorted(reports.items()) if r.get("error")]
        if errors:
            raise WorkerFailure("; ".join(errors))
        t1 = time.perf_counter()
        assert image is not None
        full = image.data if image.rect[:2] == (0, 0) and not image.is_empty else image.to_full()
        if full.shape[:2] != image.full_shape:
            full = image.to_full()
        rgb = to_rgb8(full, snap.background)
        host = {"total": time.perf_counter() - t0, "host_gather": t1 - t0}
        host["send"] = self.last_send_s
        breakdown = aggregate((r["times"] for r in reports.values()), host)
        self.window.add(breakdown)
        return CachedFrame(snap, self.seq, rgb, breakdown)

    def _log_frame(self, cache: CachedFrame) -> None:
        breakdown = dict(cache.breakdown)
        breakdown["encode"] = {"max": cache.encode_s, "mean": cache.encode_s}
        breakdown["send"] = {"max": self.last_send_s, "mean": self.last_send_s}
        h, w = cache.rgb.shape[:2]
        self.log.write(
            {
                "seq": cache.seq,
                "version": cache.snapshot.version,
                "time": time.time(),
                "width": w,
                "height": h,
                "workers": len(self.worker_ranks),
                "strategy": self.strategy,
                "fps": self.window.fps(),
                "bytes": {f"{k[0]}": len(v) for k, v in cache.encoded.items()},
                "stats": breakdown,
            }
        )

    # ------------------------------------------------------------ output

    def _flush_all(self) -> None:
        for peer in list(self.peers.values()):
            if peer.pending:
                self._flush(peer)

    def _flush(self, peer: Peer) -> None:
        while peer.control:
            outcome = self.front.send(peer.identity, peer.control[0])
            if outcome == FULL:
                return
            if outcome == GONE:
                self._forget(peer)
                return
            size = _size(peer.control.popleft())
            peer.control_bytes -= size
            self.queued_bytes -= size
        if peer.frame is not None:
            outcome = self.front.send(peer.identity, peer.frame)
            if outcome == GONE:
                self._forget(peer)
            elif outcome != FULL:
                peer.frame = None

    def _forget(self, peer: Peer) -> None:
        self.queued_bytes -= peer.control_bytes
        peer.control.clear()
        peer.control_bytes = 0
        self.peers.pop(peer.identity, None)
