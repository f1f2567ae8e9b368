"""The gateway against the real host loop with synthetic workers
(cluster.service.local), without a browser: admission (token, Origin; the
one test of refusals, for every way the gateway is started), the hello,
coalescing of inputs with one frame in flight, host rejections passed
through, metrics."""

from __future__ import annotations

import asyncio
import json
import re
import struct
import time
from pathlib import Path

import aiohttp
import pytest

import cluster.web
from cluster.client import Client
from cluster.protocol.quality import draft_jpeg_quality
from cluster.service.local import LocalService
from cluster.style import Style
from cluster.web import BackgroundGateway, GatewayConfig
from cluster.web.session import ACK_TIMEOUT_S

pytestmark = pytest.mark.timeout(60)

TOKEN = "gateway-test-token"


@pytest.fixture(scope="module")
def gateway():
    # One render per frame request (passes=1): the tests count host frames.
    with LocalService(delay_s=0.05, style=Style(passes=1)) as host:
        with BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN)) as gw:
            gw.host = host
            yield gw


def _ws_url(gw, token=TOKEN):
    q = f"?token={token}" if token is not None else ""
    return f"ws://127.0.0.1:{gw.port}/ws{q}"


async def _recv_json(ws, kind, timeout=10):
    while True:
        msg = await asyncio.wait_for(ws.receive(), timeout)
        if msg.type == aiohttp.WSMsgType.TEXT:
            data = json.loads(msg.data)
            if data["type"] == kind:
                return data
        elif msg.type != aiohttp.WSMsgType.BINARY:
            raise AssertionError(f"socket ended: {msg.type}")


async def _recv_frame(ws, timeout=10):
    texts = []
    while True:
        msg = await asyncio.wait_for(ws.receive(), timeout)
        if msg.type == aiohttp.WSMsgType.BINARY:
            (n,) = struct.unpack("<I", msg.data[:4])
            return json.loads(msg.data[4 : 4 + n]), msg.data[4 + n :], texts
        if msg.type != aiohttp.WSMsgType.TEXT:
            raise AssertionError(f"socket ended: {msg.type}")
        texts.append(json.loads(msg.data))


async def _until(condition, timeout=10.0):
    """Poll ``condition()`` until it holds (AssertionError after ``timeout`` seconds)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not condition():
        if loop.time() > deadline:
            raise AssertionError(f"not reached within {timeout:g} s")
        await asyncio.sleep(0.02)


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 45))


@pytest.mark.parametrize(
    ("token", "origin"),
    [
        (None, None),
        ("", None),
        ("wrong-token-xyz", None),
        ("x" * 24, None),  # as long as a generated token
        (TOKEN + "x", None),  # the right token and one character more
        (TOKEN, "http://evil.example"),
    ],
    ids=["missing-token", "empty-token", "wrong-token", "token-length", "longer", "foreign-origin"],
)
def test_rejected_connections(gateway, token, origin):
    """No token, a wrong one or a foreign Origin: 403 before any WebSocket, counted."""
    rejected = gateway.metrics()["rejected_connections"]

    async def go():
        headers = {"Origin": origin} if origin else {}
        async with aiohttp.ClientSession() as s:
            with pytest.raises(aiohttp.WSServerHandshakeError) as info:
                await s.ws_connect(_ws_url(gateway, token), headers=headers)
            return info.value.status

    assert run(go()) == 403
    assert gateway.metrics()["rejected_connections"] == rejected + 1


def test_page_and_static_files_are_served(gateway):
    async def go():
        async with aiohttp.ClientSession() as s:
            out = {}
            metrics = f"/metrics?token={TOKEN}"
            for path in ("/", "/static/js/main.js", "/static/app.css", "/presets", metrics):
                async with s.get(gateway.base + path) as r:
                    out[path] = (r.status, r.content_type, await r.text())
            return out

    out = run(go())
    assert out["/"][0] == 200 and "<canvas" in out["/"][2]
    assert '<script type="module" src="static/js/main.js">' in out["/"][2]
    assert out["/static/js/main.js"][0] == 200
    assert "javascript" in out["/static/js/main.js"][1]
    assert out["/static/app.css"][1] == "text/css"
    assert isinstance(json.loads(out["/presets"][2])["presets"], list)
    assert "latency_ms" in json.loads(out[f"/metrics?token={TOKEN}"][2])


def test_every_module_of_the_page_is_served_as_javascript(gateway):
    """main.js and every module it imports, followed import by import: a module
    script is only run when it comes with a JavaScript MIME type."""

    async def go():
        served = {}
        todo = ["main.js"]
        async with aiohttp.ClientSession() as s:
            while todo:
                name = todo.pop()
                if name in served:
                    continue
                async with s.get(f"{gateway.base}/static/js/{name}") as r:
                    served[name] = (r.status, r.content_type)
                    text = await r.text()
                todo += re.findall(r'^import [^;]+ from "\./([\w-]+\.js)";', text, re.M)
        return served

    served = run(go())
    assert {"main.js", "connection.js", "frames.js", "navigation.js", "others.js"} <= set(served)
    assert all(status == 200 and "javascript" in kind for status, kind in served.values()), served
    on_disk = {p.name for p in (Path(cluster.web.__file__).parent / "static" / "js").glob("*.js")}
    assert set(served) == on_disk  # no module left unused, none missing


def test_metrics_need_the_token(gateway):
    async def go():
        async with aiohttp.ClientSession() as s:
            statuses = []
            for query in ("", "?token=", "?token=not-the-token"):
                async with s.get(gateway.base + "/metrics" + query) as r:
                    statuses.append(r.status)
            return statuses

    assert run(go()) == [403, 403, 403]


def test_hello_then_frame_with_echoed_timestamp(gateway):
    async def go():
        origin = f"http://127.0.0.1:{gateway.port}"
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gateway), headers={"Origin": origin}) as ws:
                hello = await _recv_json(ws, "hello")
                await ws.send_json({"type": "still"})
                h1, jpeg, _ = await _recv_frame(ws)
                await ws.send_json({"type": "ack", "seq": h1["seq"]})
                view = dict(hello["view"], eye=[0, 2, 2])
                await ws.send_json({"type": "view", "view": view, "t": 1234.5, "draft": True})
                h2, _, texts = await _recv_frame(ws)
                return hello, h1, jpeg, h2, texts

    hello, h1, jpeg, h2, texts = run(go())
    assert hello["volume"]["histogram"] and hello["style"]["sets"]
    assert jpeg[:2] == b"\xff\xd8"
    assert not h1["draft"] and h1["quality"] == 90
    assert h2["draft"] and h2["quality"] == draft_jpeg_quality(h2["width"] * h2["height"])
    assert h2["input_t"] == 1234.5
    assert h2["version"] > h1["version"]
    assert any(t["type"] == "view" and t["view"]["eye"] == [0, 2, 2] for t in texts)


def test_burst_of_inputs_is_coalesced_newest_wins(gateway):
    """40 views sent at once while frames are slow (50 ms each): far fewer
    frames than inputs, and the last frame shows the last view's version."""
    last_eye = [0.05 * 39, 0.0, 3.0]

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gateway)) as ws:
                hello = await _recv_json(ws, "hello")
                before = len(gateway.host.workers.commands)
                for i in range(40):
                    view = dict(hello["view"], eye=[0.05 * i, 0.0, 3.0])
                    await ws.send_json({"type": "view", "view": view, "t": float(i), "draft": True})
                frames = []
                final_version = None
                while final_version is None or not frames or frames[-1][1] < final_version:
                    msg = await asyncio.wait_for(ws.receive(), 10)
                    if msg.type == aiohttp.WSMsgType.TEXT:
                        data = json.loads(msg.data)
                        if data["type"] == "view" and data["view"]["eye"] == last_eye:
                            final_version = data["version"]
                        continue
                    (n,) = struct.unpack("<I", msg.data[:4])
                    h = json.loads(msg.data[4 : 4 + n])
                    frames.append((h["seq"], h["version"], h["input_t"]))
                    await ws.send_json({"type": "ack", "seq": h["seq"]})
                return frames, len(gateway.host.workers.commands) - before

    frames, host_frames = run(go())
    assert 1 <= len(frames) < 20, frames
    assert host_frames == len(frames)
    # The echoed timestamp is the oldest input folded into each frame, so it grows.
    ts = [f[2] for f in frames]
    assert ts == sorted(ts) and ts[0] == 0.0


def test_rejected_style_reports_host_message_and_keeps_state(gateway):
    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gateway)) as ws:
                hello = await _recv_json(ws, "hello")
                bad = json.loads(json.dumps(hello["style"]))
                bad["sets"][0]["silhouette"]["width"] = 1.7
                await ws.send_json({"type": "style", "style": bad, "sid": 1})
                err = await _recv_json(ws, "error")
                await ws.send_json({"type": "preset", "name": "no-such-preset"})
                err2 = await _recv_json(ws, "error")
                await ws.send_json({"type": "bogus"})
                err3 = await _recv_json(ws, "error")
                return hello, err, err2, err3

    hello, err, err2, err3 = run(go())
    assert err["request"] == "style" and err["code"] == "bad_style"
    assert "sets[0].silhouette.width" in err["message"] and "1.7" in err["message"]
    assert err2["request"] == "preset" and "no-such-preset" in err2["message"]
    assert err3["code"] == "bad_message" and "bogus" in err3["message"]
    assert (
        gateway.host.style.sets[0].silhouette.width
        == hello["style"]["sets"][0]["silhouette"]["width"]
    )


def test_latency_samples_reach_metrics(gateway):
    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.get(gateway.base + f"/metrics?token={TOKEN}") as r:
                before = await r.json()
            with pytest.raises(aiohttp.WSServerHandshakeError):
                await s.ws_connect(_ws_url(gateway, "not-the-token"))
            async with s.ws_connect(_ws_url(gateway)) as ws:
                await _recv_json(ws, "hello")
                await ws.send_json({"type": "latency", "samples": [10, 20, 30, 40, "x"]})
                await ws.send_json({"type": "still"})
                await _recv_frame(ws)  # the latency message was handled before
            async with s.get(gateway.base + f"/metrics?token={TOKEN}") as r:
                return before, await r.json()

    before, snap = run(go())
    assert snap["latency_ms"]["count"] >= 4
    assert (
        snap["latency_ms"]["p50"] is not None
        and snap["latency_ms"]["p95"] >= snap["latency_ms"]["p50"]
    )
    assert snap["frames_sent"] > before["frames_sent"]
    assert snap["rejected_connections"] == before["rejected_connections"] + 1


def test_notebook_example_in_docs_runs(tmp_path, monkeypatch):
    """The notebook snippet of docs/web.md, run against the real host loop."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    text = (Path(__file__).resolve().parents[2] / "docs" / "web.md").read_text()
    section = text.split("## From a notebook", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    with LocalService() as host:
        code = code.replace("tcp://127.0.0.1:5555", host.endpoint)
        monkeypatch.setattr(plt, "show", lambda: None)
        scope: dict = {}
        exec(compile(code, "docs/web.md", "exec"), scope)
        image = scope["image"]
        assert image.shape == (320, 320, 3) and image.dtype.name == "uint8"
        assert host.style.sets[0].silhouette.width == 0.35
        assert host.style.background == (0.12, 0.12, 0.14)
        assert host.view.eye == (1.8, 1.2, 2.0)
        plt.savefig(tmp_path / "notebook.png")
        plt.close("all")
    assert (tmp_path / "notebook.png").stat().st_size > 1000


def test_one_frame_in_flight_until_the_page_acks(gateway):
    """Without an ack the gateway holds the next frame (up to ACK_TIMEOUT_S);
    the ack releases it at once, showing the newest input."""

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gateway)) as ws:
                hello = await _recv_json(ws, "hello")
                await ws.send_json({"type": "still"})
                first, _, _ = await _recv_frame(ws)
                for i in range(3):
                    view = dict(hello["view"], eye=[0.1 * i, 0.5, 3.0])
                    await ws.send_json({"type": "view", "view": view, "draft": True})
                with pytest.raises(TimeoutError):
                    await _recv_frame(ws, timeout=ACK_TIMEOUT_S / 4)
                await ws.send_json({"type": "ack", "seq": first["seq"]})
                second, _, texts = await _recv_frame(ws, timeout=ACK_TIMEOUT_S / 2)
                return first, second, texts

    first, second, texts = run(go())
    assert second["seq"] == first["seq"] + 1
    views = [t["view"]["eye"] for t in texts if t["type"] == "view"]
    assert views[-1] == [0.2, 0.5, 3.0]  # only the newest of the three was applied
    assert len(views) == 1


def test_service_wide_errors_reach_the_page_as_fatal():
    """A worker fails: the host tells every client and stops; the page hears it as fatal."""

    async def go(gw, host):
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gw)) as ws:
                await _recv_json(ws, "hello")
                host.workers.error = "worker rank 2: RuntimeError: GL context lost"
                return await _recv_json(ws, "error")

    with LocalService() as host:
        with BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN)) as gw:
            err = run(go(gw, host))
        assert host.status == 1 and host.workers.shutdown_status == 1
    assert err["fatal"] is True and err["code"] == "worker_failure"
    assert err["request"] is None and "rank 2" in err["message"]


def test_coalesced_merge_patches_keep_every_effect(gateway):
    """Patches queued behind an unacked frame are all applied, in order; a
    whole document replaces what was queued before it."""

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gateway)) as ws:
                hello = await _recv_json(ws, "hello")
                await ws.send_json({"type": "still"})
                first, _, _ = await _recv_frame(ws)
                doc = json.loads(json.dumps(hello["style"]))
                doc["background"] = [0.5, 0.5, 0.5]
                doc["sampling"] = 3
                ops = [
                    {"style": {"sampling": 0.5}, "patch": True},  # replaced by the document
                    {"style": doc, "patch": False},
                    {"style": {"background": [0, 0, 0]}, "patch": True},
                    {"style": {"light": [0, 1, 1]}, "patch": True},
                ]
                for op in ops:
                    await ws.send_json({"type": "style", **op})
                await ws.send_json({"type": "ack", "seq": first["seq"]})
                _, _, texts = await _recv_frame(ws)
                return texts

    texts = run(go())
    st = gateway.host.style
    assert st.background == (0.0, 0.0, 0.0) and st.sampling == 3 and st.light == (0, 1, 1)
    assert len([t for t in texts if t["type"] == "style"]) == 1  # folded into one request


def test_another_clients_style_reaches_the_page_as_state_and_a_frame(gateway, monkeypatch):
    """A style set by a second client (the Python client, straight to the host)
    comes to an idle page as a ``state`` message with the host's documents,
    followed by a still frame of that version; the page's own edit does not."""
    polls = []  # the host's answers to ``stats``: the session's version polls
    stats = gateway.host.service.stats

    def counted_stats():
        polls.append(time.monotonic())
        return stats()

    monkeypatch.setattr(gateway.host.service, "stats", counted_stats)
    # The page's session polls every 0.1 s instead of every second: the same
    # polls are waited for, ten times sooner.
    monkeypatch.setattr(cluster.web.session, "POLL_S", 0.1)

    async def go():
        origin = f"http://127.0.0.1:{gateway.port}"
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(_ws_url(gateway), headers={"Origin": origin}) as ws:
                hello = await _recv_json(ws, "hello")
                await ws.send_json({"type": "still"})
                h1, _, _ = await _recv_frame(ws)
                await ws.send_json({"type": "ack", "seq": h1["seq"]})
                # Our own edit: a style reply, no state message.
                style = json.loads(json.dumps(hello["style"]))
                style["sets"][0]["silhouette"]["width"] = 0.11
                await ws.send_json({"type": "style", "style": style, "sid": 1})
                h2, _, texts = await _recv_frame(ws)
                await ws.send_json({"type": "ack", "seq": h2["seq"]})
                own = [t["type"] for t in texts]
                # Two polls after our edit: a state message they caused (our own
                # version taken for another client's) would be queued before theirs.
                edited = len(polls)
                await _until(lambda: len(polls) >= edited + 2)

                def other_client():
                    with Client(gateway.host.endpoint) as c:
                        return c.patch_style({"sets": [dict(style["sets"][0], name="theirs")]})

                reply = await asyncio.to_thread(other_client)
                state = await _recv_json(ws, "state", timeout=10)
                h3, _, _ = await _recv_frame(ws, timeout=10)
                return own, h2, reply, state, h3

    own, h2, reply, state, h3 = run(go())
    assert "style" in own and "state" not in own
    assert state["version"] == reply["version"] > h2["version"]
    assert state["style"]["sets"][0]["name"] == "theirs"
    assert state["style"] == gateway.host.style.to_dict()
    assert state["view"] == gateway.host.view.to_dict()
    assert h3["version"] == state["version"] and not h3["draft"]
