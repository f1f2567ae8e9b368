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
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cluster import __version__
from cluster.host import protocol as P
from cluster.host.encode import encode, to_rgb8
from cluster.host.front import Front
from cluster.host.outbox import Outbox, Peer, Subscription
from cluster.host.state import Snapshot, State, StateError
from cluster.host.stats import Breakdown, FrameLog, FrameWindow, aggregate
from cluster.service.workers import (
    CMD_FRAME,
    Rendered,
    WorkerFailure,
    Workers,
    WorkerStartError,
)

__all__ = ["CachedFrame", "HostService", "WorkerFailure", "WorkerStartError"]

#: Host poll timeout when idle, and while output or work is pending (seconds).
IDLE_POLL_S = 0.1
BUSY_POLL_S = 0.005
#: Longest wait for the workers to take the shutdown broadcast.
SHUTDOWN_TIMEOUT_S = 10.0


@dataclass
class CachedFrame:
    """The last rendered frame: RGB8 plus encodings made so far.

    ``rgba`` is the composited float frame (premultiplied, before the
    background and the 8-bit conversion) the RGB8 was made from.
    """

    snapshot: Snapshot
    seq: int
    rgb: np.ndarray
    breakdown: Breakdown
    encoded: dict[tuple[str, int], bytes] = field(default_factory=dict)
    encode_s: float = 0.0
    logged: bool = False
    rgba: np.ndarray | None = None


class HostService:
    """Rank 0 of ``npr-cluster serve``: requests in, frames out, over any :class:`Workers`."""

    def __init__(
        self,
        workers: Workers,
        front: Front,
        state: State,
        info: dict[str, Any],
        strategy: str,
        log: FrameLog,
        persist: Callable[[State], None] | None = None,
    ) -> None:
        self.workers = workers
        self.persist = persist
        self.saved_version = state.version
        self.watchdog: Any = None
        self.internal_errors = 0
        self.worker_processes: dict[int, tuple[str, int]] = {}
        self.front = front
        self.outbox = Outbox(front.send)
        self.state = state
        self.info = info
        self.strategy = strategy
        self.log = log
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

    @property
    def peers(self) -> OrderedDict[bytes, Peer]:
        return self.outbox.peers

    # ------------------------------------------------------------ lifecycle

    def install_signals(self) -> None:
        def handle(signum: int, frame: Any) -> None:
            self.stop_reason = signal.Signals(signum).name

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, handle)

    def wait_ready(self, timeout: float | None = None) -> None:
        """Wait for every worker to load its brick; WorkerFailure if one could not."""
        self.worker_processes = self.workers.ready(timeout)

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
            self.workers.shutdown(status, SHUTDOWN_TIMEOUT_S)
        except TimeoutError:
            print(
                f"npr-cluster serve: workers did not take the shutdown within "
                f"{SHUTDOWN_TIMEOUT_S:g} s; aborting the job",
                file=sys.stderr,
                flush=True,
            )
            self.workers.abort(1)

    def _fail(self, message: str) -> None:
        print(f"npr-cluster serve: {message}", file=sys.stderr, flush=True)
        self.log.write({"event": "error", "time": time.time(), "message": message})
        self._goodbye(P.E_WORKER, message)

    def _goodbye(self, code: str, message: str) -> None:
        self.outbox.broadcast(P.make_error(None, code, message))

    # ------------------------------------------------------------ one step

    def step(self) -> None:
        busy = bool(self.frame_requests) or self.outbox.pending
        if self.front.poll(BUSY_POLL_S if busy else IDLE_POLL_S):
            for identity, frames in self.front.receive_all():
                self.handle(identity, frames)
            self._save_state()  # accepted changes are on disk before their replies go out
            self.outbox.flush_all()  # replies go out before a (slow) render starts
        self._check_worker_errors()
        if self._frame_due():
            self._deliver()
        self.outbox.flush_all()

    def _check_worker_errors(self) -> None:
        error = self.workers.poll_error()
        if error is not None:
            raise WorkerFailure(error)

    # ------------------------------------------------------------ requests

    def _save_state(self) -> None:
        if self.persist is None or self.state.version == self.saved_version:
            return
        self.saved_version = self.state.version
        try:
            self.persist(self.state)
        except (OSError, ValueError) as exc:
            print(f"npr-cluster serve: warning: cannot save --state: {exc}", file=sys.stderr)

    def _reply(self, peer: Peer, frames: list[Any]) -> None:
        self.outbox.reply(peer, frames)

    def handle(self, identity: bytes, frames: list[bytes]) -> None:
        """One request; whatever goes wrong, the peer gets an error and the host goes on."""
        peer = self.outbox.peer(identity)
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
            workers=self.workers.count,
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
            "dropped_replies": self.outbox.dropped_replies,
            "evicted_subscribers": self.outbox.evicted_subscribers,
            "internal_errors": self.internal_errors,
            "queued_bytes": self.outbox.queued_bytes,
            "version": self.state.version,
            "subscribers": subs,
            "clients": len(self.peers),
            "workers": self.workers.count,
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
            peer = self.outbox.peer(identity)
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
        self.outbox.flush_all()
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

    def frame_command(self, snap: Snapshot) -> dict[str, Any]:
        """The command the workers render ``snap`` from (an open dict; see workers.py)."""
        command: dict[str, Any] = {
            "cmd": CMD_FRAME,
            "seq": self.seq,
            "version": snap.version,
            "style_version": snap.style_version,
            "view": snap.view,
        }
        if snap.style_version != self._sent_style_version:
            # Workers keep the last style; send it only when it changed, so a
            # frame command is one small broadcast.
            command["style"] = snap.style
        return command

    def render_command(self, command: dict[str, Any]) -> Rendered:
        """The workers' composited float frame and reports for ``command``.

        Raises WorkerFailure when a worker reported an error.
        """
        if self.watchdog is not None:
            self.watchdog.frame_started()
        rendered = self.workers.render(command)
        if "style" in command:
            self._sent_style_version = command["style_version"]
        if self.watchdog is not None:
            self.watchdog.frame_done()
        errors = rendered.errors
        if errors:
            raise WorkerFailure("; ".join(errors))
        return rendered

    def render(self, snap: Snapshot, **extra: Any) -> CachedFrame:
        """One frame of ``snap`` from the workers, as RGB8 (not yet encoded).

        ``extra`` entries are added to the frame command.
        """
        self.seq += 1
        t0 = time.perf_counter()
        rendered = self.render_command({**self.frame_command(snap), **extra})
        t1 = time.perf_counter()
        rgb = to_rgb8(rendered.image, snap.background)
        host = {"total": time.perf_counter() - t0, "host_gather": t1 - t0}
        host["send"] = self.last_send_s
        breakdown = aggregate((r["times"] for r in rendered.reports.values()), host)
        self.window.add(breakdown)
        return CachedFrame(snap, self.seq, rgb, breakdown, rgba=rendered.image)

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
                "workers": self.workers.count,
                "strategy": self.strategy,
                "fps": self.window.fps(),
                "bytes": {f"{k[0]}": len(v) for k, v in cache.encoded.items()},
                "stats": breakdown,
            }
        )
