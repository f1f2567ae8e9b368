"""Frames out: encode once per (encoding, quality), answer frame requests, push to subscribers.

:class:`Delivery` holds no frame of its own: the host loop hands it the
newest frame (``latest``) and the newest final still, and it turns them into
replies through the per-peer :class:`~cluster.host.outbox.Outbox`, which never
blocks. A subscriber gets a frame only if it is newer than the last one it
got (version, then draft < pass 1 < ... < pass N), so it never sees an older
state after a newer one.
"""

from __future__ import annotations

import time
from typing import Any

from cluster.host.frames import CachedFrame, FrameRequest
from cluster.host.outbox import Outbox
from cluster.host.policy import Level
from cluster.host.stats import FrameWindow
from cluster.protocol import messages as P
from cluster.protocol.pixels import encode
from cluster.protocol.quality import AUTO, draft_jpeg_quality

#: ``(version, peer identity, client time)`` of the newest accepted update.
LastUpdate = tuple[int, bytes, Any]


def with_t(frames: list[Any], t: Any) -> bytes:
    """The header of ``frames`` with the client's timestamp ``t`` echoed in it."""
    header = P.unpack(frames[0])
    header["t"] = t
    return P.pack(header)


class Delivery:
    """Encodes frames and hands them to the peers that asked for them."""

    def __init__(self, outbox: Outbox, window: FrameWindow) -> None:
        self.outbox = outbox
        self.window = window
        #: Frames a subscriber never got because a newer one replaced it.
        self.dropped = 0

    def frame_message(self, frame: CachedFrame, rid: Any, encoding: str, quality: int) -> list:
        """The ``frame`` reply for ``frame`` (encoded once per encoding and quality)."""
        key = (encoding, quality if encoding == "jpeg" else 0)
        data = frame.encoded.get(key)
        if data is None:
            t0 = time.perf_counter()
            data = encode(frame.rgb, encoding, quality)
            frame.encode_s += time.perf_counter() - t0
            frame.encoded[key] = data
        h, w = frame.rgb.shape[:2]
        breakdown = dict(frame.breakdown)
        breakdown["encode"] = {"max": frame.encode_s, "mean": frame.encode_s}
        header = {
            "id": rid,
            "version": frame.snapshot.version,
            "seq": frame.seq,
            "encoding": encoding,
            "width": w,
            "height": h,
            "shape": [h, w, 3],
            "dtype": "uint8",
            "host_time": time.time(),
            "fps": self.window.fps(),
            "stats": breakdown,
            "step": int(frame.snapshot.view.get("time", 0)),
        }
        if encoding == "jpeg":
            header["quality"] = quality
        header["render"] = P.render_info(frame.quality, frame.size)
        return P.make_frame(header, data)

    def reply_frame(
        self, request: FrameRequest, frame: CachedFrame, override: bool = False
    ) -> None:
        """Answer ``request`` with ``frame`` (``override``: a frame of its own style or view)."""
        body = request.request.body
        frames = self.frame_message(frame, request.request.id, body["encoding"], body["quality"])
        if request.request.t is not None or override:
            header = P.unpack(frames[0])
            if request.request.t is not None:
                header["t"] = request.request.t
            if override:
                header["override"] = True
            frames[0] = P.pack(header)
        self.outbox.reply(self.outbox.peer(request.identity), frames)

    def answer_stills(
        self, requests: list[FrameRequest], final: CachedFrame | None
    ) -> list[FrameRequest]:
        """Answer the still requests ``final`` satisfies; returns the ones still waiting."""
        if final is None:
            return requests
        keep = []
        for request in requests:
            if not request.draft and final.snapshot.version >= request.min_version:
                self.reply_frame(request, final)
            else:
                keep.append(request)
        return keep

    def answer_drafts(self, requests: list[FrameRequest], frame: CachedFrame) -> list[FrameRequest]:
        """Answer the draft requests ``frame`` satisfies (same level, or the host's choice)."""
        keep = []
        level = Level(frame.quality.ratio, frame.quality.spacing)
        for request in requests:
            render = request.request.body["render"]
            if (
                request.draft
                and frame.snapshot.version >= request.min_version
                and all(
                    render[k] is None or render[k] == getattr(level, k)
                    for k in ("ratio", "spacing")
                )
            ):
                self.reply_frame(request, frame)
            else:
                keep.append(request)
        return keep

    def push_latest(self, latest: CachedFrame | None, last_update: LastUpdate | None) -> None:
        """``latest`` to every subscriber that has had neither it nor anything newer.

        The peer whose update made this version gets its timestamp echoed (``t``),
        so a client can measure input-to-frame latency.
        """
        if latest is None:
            return
        for peer in self.outbox.subscribers():
            sub = peer.subscription
            assert sub is not None
            if (sub.sent_version, sub.sent_rank) >= latest.key:
                continue
            if latest.quality.kind == P.DRAFT and sub.draft_encoding is not None:
                encoding, asked = sub.draft_encoding, sub.draft_quality or sub.quality
                if asked == AUTO:  # by the draft's pixel count (the one rule)
                    quality = draft_jpeg_quality(latest.rgb.shape[0] * latest.rgb.shape[1])
                else:
                    quality = int(asked)
            else:
                encoding, quality = sub.encoding, sub.quality
            frames = self.frame_message(latest, sub.id, encoding, quality)
            lu = last_update
            if lu is not None and lu[0] == latest.snapshot.version and lu[1] == peer.identity:
                if lu[2] is not None:
                    frames[0] = with_t(frames, lu[2])
            if self.outbox.push(peer, frames):
                self.dropped += 1  # the older undelivered frame is stale now
            sub.sent_version, sub.sent_rank = latest.key

    def record(self, frame: CachedFrame, send_s: float) -> dict[str, Any]:
        """The frame log's record of ``frame`` (its stages, bytes per encoding, quality)."""
        breakdown = dict(frame.breakdown)
        breakdown["encode"] = {"max": frame.encode_s, "mean": frame.encode_s}
        breakdown["send"] = {"max": send_s, "mean": send_s}
        h, w = frame.rgb.shape[:2]
        return {
            "seq": frame.seq,
            "version": frame.snapshot.version,
            "time": time.time(),
            "width": w,
            "height": h,
            "fps": self.window.fps(),
            "bytes": {f"{k[0]}": len(v) for k, v in frame.encoded.items()},
            "render": P.render_info(frame.quality, frame.size),
            "stats": breakdown,
            "step": int(frame.snapshot.view.get("time", 0)),
        }
