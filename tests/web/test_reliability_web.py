"""The browser gateway under hostile input (its public entry points, the real host
loop with synthetic workers).

Hostile WebSocket messages (not JSON, JSON of the wrong shape, a binary
frame, bad documents, one over the 1 MiB message cap) never take the gateway
down: the session answers its next input, and a fresh session still gets a
hello and a frame. (Admission, the token and Origin refusals:
test_web_gateway.py.)
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct

import aiohttp
import pytest
import zmq.asyncio

from cluster.service.local import LocalService
from cluster.web import BackgroundGateway, GatewayConfig
from cluster.web.hostlink import HostError, HostLink

pytestmark = pytest.mark.timeout(90)

TOKEN = "reliability-test-token"


@pytest.fixture(scope="module")
def gateway():
    with LocalService() as host:
        with BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN)) as gw:
            yield gw


def url(gw, token=TOKEN):
    return f"ws://127.0.0.1:{gw.port}/ws" + (f"?token={token}" if token is not None else "")


async def first(ws, want, timeout=15):
    """The first TEXT message of type ``want`` (or True for any binary frame)."""
    while True:
        msg = await asyncio.wait_for(ws.receive(), timeout)
        if msg.type == aiohttp.WSMsgType.BINARY and want == "frame":
            return True
        if msg.type == aiohttp.WSMsgType.TEXT and json.loads(msg.data).get("type") == want:
            return json.loads(msg.data)
        if msg.type not in (aiohttp.WSMsgType.TEXT, aiohttp.WSMsgType.BINARY):
            return None


async def answered(ws, n, timeout=15):
    """True once a frame or ``done`` answers the page's input ``n``; False if the socket ends."""
    while True:
        msg = await asyncio.wait_for(ws.receive(), timeout)
        if msg.type == aiohttp.WSMsgType.BINARY:
            (size,) = struct.unpack("<I", msg.data[:4])
            if json.loads(msg.data[4 : 4 + size]).get("input_n") == n:
                return True
        elif msg.type == aiohttp.WSMsgType.TEXT:
            data = json.loads(msg.data)
            if data.get("type") == "done" and data.get("input_n") == n:
                return True
        else:
            return False


def test_hostile_websocket_messages_do_not_take_the_gateway_down(gateway):
    origin = {"Origin": f"http://127.0.0.1:{gateway.port}"}
    junk = [
        "not json at all",
        "[1, 2, 3]",
        '{"type": 5}',
        '{"type": "explode"}',
        '{"type": "view", "view": {"eye": [NaN, 0, 1]}}',
        '{"type": "view", "view": "x"}',
        '{"type": "style", "style": {"sets": [{"silhouette": {"width": 7}}]}, "patch": true}',
        '{"type": "preset", "name": {"a": 1}}',
        '{"type": "ack", "seq": "x"}',
        '{"type": "latency", "samples": [1e400, -1, "x"]}',
        json.dumps({"type": "view", "view": {"size": [100000, 1]}}),
    ]

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url(gateway), headers=origin) as ws:
                assert await first(ws, "hello")
                for text in junk:
                    await ws.send_str(text)
                await ws.send_bytes(b"\x00\x01binary junk")
                # Handled in order: the next input is answered once the host has
                # seen (and refused) the documents above.
                await ws.send_str(json.dumps({"type": "still", "n": 1}))
                assert await answered(ws, 1)
            try:  # over the 1 MiB cap: the gateway closes this socket only
                async with s.ws_connect(url(gateway), headers=origin) as ws:
                    await first(ws, "hello")
                    await ws.send_str(json.dumps({"type": "view", "pad": "x" * (2 << 20)}))
                    await asyncio.wait_for(ws.receive(), 10)
            except (TimeoutError, aiohttp.ClientError):
                pass
            async with s.ws_connect(url(gateway), headers=origin) as ws:
                hello = await first(ws, "hello")
                assert hello is not None and "view" in hello
                await ws.send_str(json.dumps({"type": "still"}))
                return await first(ws, "frame")

    assert asyncio.run(asyncio.wait_for(go(), 60))


def test_a_host_that_never_takes_the_requests_times_them_out():
    """Nothing listens at the endpoint: the DEALER queues requests up to its
    send high-water mark (1000), then its send would wait forever. Every
    request's deadline covers its send too, so all of them time out."""
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]

    async def go():
        ctx = zmq.asyncio.Context()
        link = HostLink(ctx, f"tcp://127.0.0.1:{port}", timeout=0.5)
        try:
            requests = asyncio.gather(
                *(link.request("hello") for _ in range(1100)), return_exceptions=True
            )
            # The guard raises TimeoutError (failing the test) if a send hangs.
            return await asyncio.wait_for(requests, 20)
        finally:
            await link.close()
            ctx.term()

    results = asyncio.run(go())
    assert len(results) == 1100
    assert all(isinstance(r, HostError) and r.code == "timeout" for r in results), {
        type(r).__name__ for r in results
    }
    assert "did not answer 'hello' within 0.5 s" in results[-1].message
