"""The browser client: an aiohttp gateway and a plain HTML/CSS/JS page.

The gateway serves the page and bridges each browser WebSocket to its own
ZeroMQ DEALER connection to the host (``cluster.protocol.messages`` defines the
wire format; this package only uses its helpers)::

    browser page  --WebSocket (JSON inputs, binary frames)-->  gateway.py
        ^                                                        |
        |  newest frame wins: one frame in flight per page,   session.py
        |  inputs coalesced while it is out                       |
        +---------------------------------------------  hostlink.py (zmq.asyncio DEALER)
                                                                  |
                                                           host ROUTER (rank 0)

``messages.py`` parses and checks what the page sends (and packs the frames
it gets), ``inputs.py`` coalesces the page's pending inputs, ``frames.py``
says what each pushed frame is and which inputs it shows. ``security.py``
checks the per-launch token and the WebSocket Origin, ``metrics.py`` keeps
the input-to-display latencies that pages report (served as
``GET /metrics``). The page itself is in ``static/`` (ES modules, no build
step); the page's messages are described in ``docs/web.md``.
"""

from cluster.web.gateway import BackgroundGateway, GatewayConfig, create_app, run_gateway

__all__ = ["BackgroundGateway", "GatewayConfig", "create_app", "run_gateway"]
