"""The host's replies made of fields: ``hello``, ``stats``, and ``ok`` to play or upload_sphere.

See docs/protocol.md.

Functions of a running :class:`~cluster.host.service.HostService` (passed in,
not imported: the service calls them).
"""

from __future__ import annotations

import time
from typing import Any

from cluster.protocol import messages as P
from cluster.protocol.errors import E_BAD_VALUE, ProtocolError
from cluster.protocol.quality import MAX_SPACING, RATIOS
from cluster.protocol.startup import ready_fields
from cluster.style.errors import StyleError
from cluster.style.spheres import register_upload
from cluster.version import __version__


def hello_fields(host: Any) -> dict[str, Any]:
    """The fields of the ``hello`` reply once the service is ready."""
    return {
        "protocol": P.PROTOCOL_VERSION,
        "server": f"npr-cluster {__version__}",
        "workers": host.workers.count,
        "strategy": host.strategy,
        "volume": host.info,
        "view": host.state.view.to_dict(),
        "style": host.state.style.to_dict(),
        "version": host.state.version,
        "encodings": list(P.ENCODINGS),
        "playback": host.player.state_map(),
        "render": {
            "ratios": list(RATIOS),
            "max_spacing": MAX_SPACING,
            "interactive_fps": host.policy.fps,
        },
        **ready_fields(),
    }


def stats_fields(host: Any) -> dict[str, Any]:
    """The fields of the ``stats`` reply."""
    subs = sum(1 for p in host.peers.values() if p.subscription is not None)
    latest = host.latest
    return {
        **ready_fields(),
        "fps": host.window.fps(),
        "frames": host.window.count,
        "dropped": host.delivery.dropped,
        "dropped_replies": host.outbox.dropped_replies,
        "evicted_subscribers": host.outbox.evicted_subscribers,
        "internal_errors": host.internal_errors,
        "queued_bytes": host.outbox.queued_bytes,
        "version": host.state.version,
        "subscribers": subs,
        "clients": len(host.peers),
        "workers": host.workers.count,
        "strategy": host.strategy,
        "last": host.window.last,
        "mean": host.window.mean(),
        "uptime": time.time() - host.started,
        "render": None if latest is None else P.render_info(latest.quality, latest.size),
        "policy": host.policy.stats(host.state.view.width * host.state.view.height),
        "playback": host.player.state_map(),
    }


def side_fields(host: Any, req: P.ClientRequest) -> dict[str, Any]:
    """The fields of the ``ok`` reply to a ``play`` or an ``upload_sphere`` request.

    Raises :class:`ProtocolError` for a refused one; neither changes the
    style or the view. An upload's PNG is decoded and kept (its name in
    ``image``, for ``sets[k].lit_sphere.image``; docs/protocol.md#upload_sphere).
    """
    if req.type == P.UPLOAD_SPHERE:
        try:
            return {"image": register_upload(req.body["png"])}
        except StyleError as exc:
            raise ProtocolError(E_BAD_VALUE, str(exc), "png") from None
    fields: dict[str, Any] = host.player.request(req)
    return fields
