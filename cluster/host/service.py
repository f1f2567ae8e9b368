"""The host loop (rank 0): requests in, one broadcast per frame, frames out.

::

    loop:  poll front (timeout; none while a frame is due) --> drain ALL requests
           apply updates to State (validated; each bumps the version)
           what next (cluster.host.policy)? a draft of the newest version while
               updates keep coming; its still passes 1..N once they pause;
               the remaining passes of the state a frame request asked for
           broadcast view+style+quality -> workers render/compose -> gather
               (a still pass joins the running mean of its version's passes)
               over background; cluster.host.delivery encodes once per
               (encoding, quality) and answers requests and subscribers
           flush per-peer outboxes (never blocks; latest frame wins)
           check workers' error channel

Draining before rendering is the coalescing: a burst of updates costs one
frame at the newest version. Deciding only at frame boundaries is the
abandonment: a new version's draft replaces the old version's remaining
passes. Nothing here blocks on a slow client.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from cluster.host.delivery import Delivery
from cluster.host.frames import CachedFrame, FrameRequest, Progress
from cluster.host.front import Front
from cluster.host.outbox import Outbox, Peer, Subscription
from cluster.host.overrides import Overrides
from cluster.host.player import Player
from cluster.host.policy import FULL_DRAFT, Policy
from cluster.host.replies import hello_fields, side_fields, stats_fields
from cluster.host.state import Snapshot, State, StateError
from cluster.host.stats import FrameLog, FrameWindow, aggregate
from cluster.host.workers import (
    CMD_FRAME,
    Rendered,
    UnreadableStep,
    WorkerFailure,
    Workers,
    WorkerStartError,
)
from cluster.protocol import messages as P
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import Quality
from cluster.style.halo import frame_with_halo
from cluster.style.refinement import Refinement, still_pass

__all__ = ["CachedFrame", "HostService", "WorkerFailure", "WorkerStartError"]

#: Host poll timeout when idle, and while output or work is pending (seconds).
IDLE_POLL_S = 0.1
BUSY_POLL_S = 0.005
#: Longest wait for the workers to take the shutdown broadcast.
SHUTDOWN_TIMEOUT_S = 10.0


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
        policy: Policy | None = None,
    ) -> None:
        self.workers = workers
        self.policy = policy if policy is not None else Policy()
        self.progress: Progress | None = None  # of the version being refined
        self.final: CachedFrame | None = None  # the newest final still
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
        self.frame_requests: list[FrameRequest] = []
        self.overrides = Overrides()  # frame requests of their own style or view
        self.window = FrameWindow()
        self.delivery = Delivery(self.outbox, self.window)
        self.latest: CachedFrame | None = None  # the newest frame rendered
        self.seq = 0
        self._sent_style_version: Any = None  # workers hold the style of this version
        self.last_send_s = 0.0
        self.last_update: tuple[int, bytes, Any] | None = None  # (version, identity, t)
        self.stop_reason: str | None = None
        self.started = time.time()
        self.player = Player(state, workers, str(info.get("name") or "the volume"), self._warn)

    @property
    def peers(self) -> OrderedDict[bytes, Peer]:
        return self.outbox.peers

    # ------------------------------------------------------------ lifecycle

    def install_signals(self) -> None:
        def handle(signum: int, frame: Any) -> None:
            self.stop_reason = signal.Signals(signum).name

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, handle)

    def wait_ready(self, timeout: float | None = None, progress: Any = None) -> None:
        """Wait for every worker to load its brick (``progress``: see Workers.ready)."""
        self.worker_processes = self.workers.ready(timeout, progress)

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
        now = time.monotonic()
        if self.player.tick(now):  # a time series' next step: an update like any other
            self.last_update = (self.state.version, b"", None)
            self.policy.updated(now)
        plan = self._plan(now)
        timeout = min(IDLE_POLL_S, self.player.timeout(now) or IDLE_POLL_S)
        if isinstance(plan, float):
            timeout = min(timeout, plan)  # the idle gap ends then
        elif plan is not None or self.overrides.waiting:
            timeout = 0.0  # a frame is due: only drain what has arrived
        if self.outbox.pending:
            timeout = min(timeout, BUSY_POLL_S)
        if self.front.poll(timeout):
            for identity, frames in self.front.receive_all():
                self.handle(identity, frames)
            self._save_state()  # accepted changes are on disk before their replies go out
            self.outbox.flush_all()  # replies go out before a (slow) render starts
        self._check_worker_errors()
        self._frames()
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
        elif kind == P.FRAME and "override" in req.body:
            error = self.overrides.add(self.state, identity, req)
            if error is not None:
                self._reply(peer, error)
        elif kind == P.FRAME:
            self.frame_requests.append(FrameRequest(identity, req, self.state.version))
        elif kind == P.SUBSCRIBE:
            body = req.body
            peer.subscription = Subscription(
                req.id,
                body["encoding"],
                body["quality"],
                draft_encoding=body["draft_encoding"],
                draft_quality=body["draft_quality"],
            )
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
        elif kind in (P.PLAY, P.UPLOAD_SPHERE):
            try:
                self._reply(peer, P.make_reply(P.OK, req.id, **side_fields(self, req)))
            except P.ProtocolError as exc:
                self._reply(peer, P.make_error(req.id, exc.code, exc.message, exc.field))

    def _hello(self, req: P.ClientRequest) -> list[bytes]:
        return P.make_reply(P.HELLO, req.id, **hello_fields(self))

    def _update(self, peer: Peer, req: P.ClientRequest) -> None:
        try:
            if req.type == P.SET_VIEW:
                step = self.state.view.time
                doc = self.state.set_view(req.body["view"], req.body["patch"])
                extra = {"view": doc}
                if doc["time"] != step:
                    self.player.seeked()
            else:
                doc = self.state.set_style(req.body["style"], req.body["patch"])
                extra = {"style": doc}
        except StateError as exc:
            code = P.E_BAD_VIEW if exc.what == "view" else P.E_BAD_STYLE
            self._reply(peer, P.make_error(req.id, code, str(exc), exc.field))
            return
        self.last_update = (self.state.version, peer.identity, req.t)
        self.policy.updated(time.monotonic())
        self._reply(peer, P.make_reply(P.OK, req.id, version=self.state.version, **extra))

    def stats(self) -> dict[str, Any]:
        return stats_fields(self)

    # ------------------------------------------------------------ frames

    def _current(self) -> Progress:
        """The progress of the current state version (a fresh one when it moved on)."""
        prog = self.progress
        if prog is None or prog.snapshot.version != self.state.version:
            prog = Progress(self.state.snapshot())
        return prog

    def _plan(self, now: float) -> tuple[Progress, Quality] | float | None:
        """What to render next: (whose, quality); a float: wait that long; None: nothing.

        Frame requests come first (a draft of the current state; the remaining
        passes of the state a still request saw), then the policy's choice for
        subscribers. Only ``self.progress`` changes state, in :meth:`_frames`.
        """
        drafts = [r for r in self.frame_requests if r.draft]
        if drafts:
            prog = self._current()
            level = drafts[0].level(self.policy, prog.pixels)
            return prog, Quality(P.DRAFT, level.ratio, level.spacing, seed=1)
        if self.frame_requests:
            need = min(r.min_version for r in self.frame_requests)
            pinned = self.progress  # its passes go on even if the state has moved on
            if (
                pinned is None
                or pinned.snapshot.version < need
                or pinned.passes_done >= pinned.passes
            ):
                pinned = self._current()
            if pinned.passes_done < pinned.passes:
                return pinned, pinned.next_still_quality()
            return None
        if not self.outbox.subscribers():
            return None
        prog = self._current()
        if prog.drafted and self.player.playing:
            return None  # while a series plays its steps are drafts; a pause refines
        step = self.policy.next(prog.drafted, prog.passes_done, prog.passes, prog.pixels, now)
        if isinstance(step, Quality):
            return prog, step
        return step

    def _frames(self) -> None:
        """Answer what can be answered, render one frame if one is due, deliver it."""
        self._answer_stills()
        self.delivery.push_latest(self.latest, self.last_update)
        if self.overrides.render_next(self.render, self.delivery):
            return  # one per frame boundary; the shared state's frames go on next step
        plan = self._plan(time.monotonic())
        if plan is None or isinstance(plan, float):
            return
        prog, quality = plan
        self.progress = prog
        t0 = time.perf_counter()
        if quality.kind == P.STILL and prog.refinement is None:
            prog.refinement = Refinement(prog.passes)
        reused = quality == still_pass(1, prog.passes) and prog.full_draft is not None
        if reused:
            self.seq += 1
            breakdown = dict(self.latest.breakdown) if self.latest is not None else {}
            self.latest = prog.still_from_draft(self.seq, quality, breakdown)
        else:
            try:
                self.latest = self.render(prog.snapshot, quality, prog.refinement)
            except UnreadableStep as exc:  # the frame is void; an earlier step is shown
                self._unreadable(exc)
                return
        t1 = time.perf_counter()
        if quality.kind == P.DRAFT:
            prog.drafted = True
            if quality == FULL_DRAFT:
                prog.full_draft = self.latest.rgba
            self.frame_requests = self.delivery.answer_drafts(self.frame_requests, self.latest)
        elif self.latest.final:
            self.final = self.latest
            self._answer_stills()
        self.delivery.push_latest(self.latest, self.last_update)
        self.outbox.flush_all()
        self.last_send_s = time.perf_counter() - t1
        if not reused:  # the chooser learns from rendered frames only
            self.policy.rendered(quality, prog.pixels, time.perf_counter() - t0)
        if not self.latest.logged:
            self.latest.logged = True
            record = self.delivery.record(self.latest, self.last_send_s)
            self.log.write({**record, "workers": self.workers.count, "strategy": self.strategy})

    def _warn(self, text: str) -> None:
        print(f"npr-cluster serve: warning: {text}", file=sys.stderr, flush=True)
        self.log.write({"event": "warning", "time": time.time(), "message": text})

    def _unreadable(self, exc: UnreadableStep) -> None:
        self.player.unreadable(exc.step, exc.message)
        self.last_update = (self.state.version, b"", None)
        self.policy.updated(time.monotonic())

    def _answer_stills(self) -> None:
        self.frame_requests = self.delivery.answer_stills(self.frame_requests, self.final)

    def frame_command(self, snap: Snapshot) -> dict[str, Any]:
        """The command the workers render ``snap`` from (an open dict; see workers.py)."""
        command: dict[str, Any] = {
            "cmd": CMD_FRAME,
            "seq": self.seq,
            "version": snap.version,
            "style_version": snap.style_version,
            "view": snap.view,
        }
        if self.player.series:
            command["window"] = self.player.window()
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
        self.player.rendered(rendered)
        if "style" in command:
            self._sent_style_version = command["style_version"]
        if self.watchdog is not None:
            self.watchdog.frame_done()
        errors = rendered.errors
        if errors:
            raise WorkerFailure("; ".join(errors))
        if rendered.step_error is not None:
            raise UnreadableStep(*rendered.step_error)
        return rendered

    def render(
        self, snap: Snapshot, quality: Quality, refinement: Refinement | None = None
    ) -> CachedFrame:
        """One frame of ``snap`` at ``quality`` from the workers, as RGB8 (not yet encoded).

        A still pass is added to ``refinement`` (its version's passes so far) and
        the frame shows their running mean; a draft is shown as rendered, at its
        reduced size.
        """
        self.seq += 1
        t0 = time.perf_counter()
        command = {**self.frame_command(snap), "quality": dataclasses.asdict(quality)}
        rendered = self.render_command(command)
        t1 = time.perf_counter()
        image = rendered.image
        if rendered.depth is not None:  # the halo, on each pass before the mean
            radius = float(self.state.meta.radius)
            image = frame_with_halo(image, rendered.depth, snap.style, radius, snap.view["size"][0])
        t2 = time.perf_counter()
        if quality.kind == P.STILL and refinement is not None:
            image = refinement.add(image)
        rgb = to_rgb8(image, snap.background)
        host = {"total": time.perf_counter() - t0, "host_gather": t1 - t0}
        if rendered.depth is not None:
            host["halo"] = t2 - t1
        host["send"] = self.last_send_s
        breakdown = aggregate((r["times"] for r in rendered.reports.values()), host)
        self.window.add(breakdown)
        return CachedFrame(snap, self.seq, rgb, breakdown, rgba=image, quality=quality)
