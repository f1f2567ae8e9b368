"""The aiohttp application: page, static files, WebSocket bridge, metrics.

Routes::

    GET /            the page (index.html)
    GET /static/...  its CSS and JavaScript (no build step)
    GET /ws?token=T  WebSocket; token and Origin checked before the upgrade
    GET /metrics?token=T  JSON: latency p50/p95 reported by pages, counters
    GET /presets     JSON: names of the built-in style presets
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import threading
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import zmq.asyncio
from aiohttp import web

from cluster.errors import UserError
from cluster.security import is_loopback_host
from cluster.style import presets
from cluster.web import security
from cluster.web.frames import JpegSettings
from cluster.web.hostlink import HostLink
from cluster.web.metrics import Metrics
from cluster.web.session import Session
from cluster.web.thumbnails import ThumbnailCache

log = logging.getLogger(__name__)

STATIC = Path(str(resources.files("cluster.web") / "static"))


@dataclass
class GatewayConfig:
    """What the gateway needs; the ``web`` command builds it from arguments."""

    connect: str = "tcp://127.0.0.1:5555"
    host: str = "127.0.0.1"
    port: int = 8080
    token: str = field(default_factory=security.new_token)
    quality: int = 90
    draft_quality: int | str = "auto"  # or 1..100 (cluster.web.frames.JpegSettings)
    timeout_s: float = 30.0
    curve: Any = None  # cluster.security.ClientKeys or None

    def url(self, port: int | None = None) -> str:
        host = self.host
        if host in ("0.0.0.0", "", "::"):
            host = "127.0.0.1"
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{port or self.port}/?token={self.token}"


#: Keys of the application state (aiohttp wants typed AppKeys).
CONFIG = web.AppKey("config", GatewayConfig)
METRICS = web.AppKey("metrics", Metrics)
ZMQ = web.AppKey("zmq", zmq.asyncio.Context)
SOCKETS: web.AppKey[set[Any]] = web.AppKey("sockets", set)
THUMBNAILS = web.AppKey("thumbnails", ThumbnailCache)


def preset_names() -> list[str]:
    """Names of the built-in presets, from ``cluster.style.presets``."""
    return list(presets.names())


async def _index(request: web.Request) -> web.StreamResponse:
    return web.FileResponse(
        STATIC / "index.html", headers={"Cache-Control": "no-store", "X-Frame-Options": "DENY"}
    )


async def _favicon(request: web.Request) -> web.Response:
    return web.Response(status=204)


async def _metrics(request: web.Request) -> web.Response:
    # Behind the token: session counts and latencies say when and how the
    # service is used, which is nobody else's business.
    if not security.token_ok(request.query.get("token"), request.app[CONFIG].token):
        raise web.HTTPForbidden(text="missing or wrong token (GET /metrics?token=T)")
    return web.json_response(request.app[METRICS].snapshot())


async def _presets(request: web.Request) -> web.Response:
    return web.json_response({"presets": preset_names()})


async def _websocket(request: web.Request) -> web.StreamResponse:
    config = request.app[CONFIG]
    metrics = request.app[METRICS]
    if not security.token_ok(request.query.get("token"), config.token):
        metrics.rejected_connections += 1
        raise web.HTTPForbidden(text="missing or wrong token (use the URL printed at start)")
    origin = request.headers.get("Origin")
    if not security.origin_ok(origin, request.headers.get("Host")):
        metrics.rejected_connections += 1
        raise web.HTTPForbidden(text=f"origin {origin!r} is not this gateway's page")
    ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=1 << 20)
    await ws.prepare(request)
    request.app[SOCKETS].add(ws)
    metrics.sessions_open += 1
    metrics.sessions_total += 1
    link = HostLink(request.app[ZMQ], config.connect, timeout=config.timeout_s, curve=config.curve)
    session = Session(
        ws,
        link,
        metrics,
        jpeg=JpegSettings(config.quality, config.draft_quality),
        presets=preset_names(),
        thumbnails=request.app[THUMBNAILS],
    )
    link.on_broadcast = session.on_host_broadcast
    try:
        await session.run()
    finally:
        metrics.sessions_open -= 1
        request.app[SOCKETS].discard(ws)
        await link.close()
        await ws.close()
    return ws


async def _on_shutdown(app: web.Application) -> None:
    sockets: set[Any] = app[SOCKETS]
    for ws in list(sockets):
        await ws.close(code=1001, message=b"gateway shutting down")


async def _on_cleanup(app: web.Application) -> None:
    app[ZMQ].term()


def create_app(config: GatewayConfig) -> web.Application:
    """The gateway as an aiohttp application (tests run it with aiohttp's runner)."""
    app = web.Application()
    app[CONFIG] = config
    app[METRICS] = Metrics()
    app[ZMQ] = zmq.asyncio.Context()
    app[SOCKETS] = set()
    app[THUMBNAILS] = ThumbnailCache(app[METRICS])
    app.router.add_get("/", _index)
    app.router.add_get("/ws", _websocket)
    app.router.add_get("/metrics", _metrics)
    app.router.add_get("/favicon.ico", _favicon)
    app.router.add_get("/presets", _presets)
    app.router.add_static("/static/", STATIC, show_index=False)
    app.on_shutdown.append(_on_shutdown)
    app.on_cleanup.append(_on_cleanup)
    return app


async def start(config: GatewayConfig) -> tuple[web.AppRunner, int]:
    """Start serving; returns the runner and the bound port (for ``port=0``)."""
    runner = web.AppRunner(create_app(config), access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, config.host, config.port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise UserError(
            f"cannot listen on {config.host}:{config.port} (--host/--port): {exc.strerror}"
        ) from None
    # The bound address tells the real port when asked for port 0.
    port = runner.addresses[0][1] if runner.addresses else config.port
    return runner, port


def run_gateway(config: GatewayConfig, ready: Any = None) -> None:
    """Serve until interrupted; prints the URL (with the token) once listening."""

    async def main() -> None:
        runner, port = await start(config)
        url = config.url(port)
        print(
            f"npr-cluster web: open {url} (service at {config.connect}; Ctrl-C stops)", flush=True
        )
        if not is_loopback_host(config.host):
            print(
                f"npr-cluster web: warning: listening on {config.host}, reachable from the "
                "network; only the token guards the service",
                flush=True,
            )
        if ready is not None:
            ready(url)
        stop = asyncio.Event()
        with contextlib.suppress(NotImplementedError):  # no signal handlers on some platforms
            asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
        try:
            await stop.wait()
        finally:
            await runner.cleanup()

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(main())


class BackgroundGateway:
    """The gateway on its own event loop in a daemon thread (tests, notebooks).

    ``with BackgroundGateway(config) as gw: gw.url`` - stopped on exit.
    """

    def __init__(self, config: GatewayConfig) -> None:
        self.config = config
        self.port: int | None = None
        self._loop = asyncio.new_event_loop()
        self._runner: web.AppRunner | None = None
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._main, name="npr-web", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        if self._error is not None:
            raise self._error
        if self.port is None:
            raise RuntimeError("the gateway did not start within 30 s")

    def _main(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._runner, self.port = self._loop.run_until_complete(start(self.config))
        except BaseException as exc:  # handed to the starting thread
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        self._loop.run_forever()
        self._loop.run_until_complete(self._runner.cleanup())
        self._loop.close()

    @property
    def url(self) -> str:
        return self.config.url(self.port)

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def metrics(self) -> dict[str, Any]:
        """The gateway's metrics snapshot, read on its own loop."""

        async def snap() -> dict[str, Any]:
            assert self._runner is not None
            return self._runner.app[METRICS].snapshot()

        return asyncio.run_coroutine_threadsafe(snap(), self._loop).result(10)

    def close(self) -> None:
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10)

    def __enter__(self) -> BackgroundGateway:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
