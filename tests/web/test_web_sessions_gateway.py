"""The gateway's session and capture messages without a browser (real host loop,
synthetic workers): a session is checked whole and applied as one style and one
view; a capture is the final still of its own view and style, the shared state
untouched; refusals name the field and change nothing."""

from __future__ import annotations

import aiohttp
import pytest
from test_web_gateway import TOKEN, _recv_frame, _recv_json, _ws_url, run

from cluster.service.local import LocalService
from cluster.style import Style, View
from cluster.web import BackgroundGateway, GatewayConfig

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def gateway():
    with LocalService(style=Style(passes=2), view=View(size=(64, 64))) as host:
        with BackgroundGateway(GatewayConfig(connect=host.endpoint, port=0, token=TOKEN)) as gw:
            gw.host = host
            yield gw


async def _page(gw, session: aiohttp.ClientSession):
    origin = f"http://127.0.0.1:{gw.port}"
    ws = await session.ws_connect(_ws_url(gw), headers={"Origin": origin}, max_msg_size=0)
    hello = await _recv_json(ws, "hello")
    return ws, hello


def test_session_is_checked_whole_then_applied(gateway):
    host = gateway.host
    view = View(eye=(2.0, 1.0, 2.0), size=(48, 40), clip=((0.0, 0.0, 1.0, 0.2),))
    style = Style.from_dict({"passes": 1, "background": [0.3, 0.2, 0.1]})

    async def go():
        async with aiohttp.ClientSession() as s:
            ws, hello = await _page(gateway, s)
            before = (host.view, host.style)
            bad = {"format": "npr-cluster-session", "version": 1, "style": {"passes": 99}}
            await ws.send_json({"type": "session", "session": bad, "origin": "f.json", "n": 1})
            error = await _recv_json(ws, "error")
            done = await _recv_json(ws, "done")
            refused = (host.view, host.style) == before
            volume = {k: hello["volume"][k] for k in ("id", "name", "source")}
            doc = {"format": "npr-cluster-session", "version": 1, "volume": volume}
            doc.update(view=view.to_dict(), style=style.to_dict())
            await ws.send_json({"type": "session", "session": doc, "origin": "g.json", "n": 2})
            applied = await _recv_json(ws, "session")
            await ws.close()
            return error, done, refused, applied

    error, done, refused, applied = run(go())
    assert (
        error["request"] == "session"
        and "f.json: style: passes must be in [1, 64]" in (error["message"])
    )
    assert done["input_n"] == 1 and refused
    assert applied["ok"] and applied["note"] == "" and applied["origin"] == "g.json"
    assert host.view == view and host.style == style


def test_capture_is_a_still_of_its_own_view_and_style(gateway):
    host = gateway.host

    async def go():
        async with aiohttp.ClientSession() as s:
            ws, hello = await _page(gateway, s)
            shared = (host.view, host.style, hello["version"])
            view = dict(hello["view"], size=[90, 30])
            style = dict(hello["style"], passes=3, background=[0, 0, 1])
            await ws.send_json({"type": "capture", "id": 7, "view": view, "style": style})
            header, png, _ = await _recv_frame(ws)
            await ws.send_json(
                {"type": "capture", "id": 8, "view": dict(view, size=[5000, 30]), "style": style}
            )
            error = await _recv_json(ws, "error")
            await ws.send_json({"type": "capture", "id": 9, "view": "x", "style": style})
            shape = await _recv_json(ws, "error")
            await ws.close()
            return shared, header, png, error, shape

    shared, header, png, error, shape = run(go())
    assert header["capture"] == 7 and header["encoding"] == "png" and png[:4] == b"\x89PNG"
    assert (header["width"], header["height"]) == (90, 30)
    assert header["final"] and not header["draft"] and header["passes"] == 3
    assert (host.view, host.style) == shared[:2]  # the shared state is untouched
    assert error["request"] == "capture" and error["capture"] == 8
    assert (
        error["code"] == "bad_view"
        and "size[0] must be in [1, 4096], got 5000" in (error["message"])
    )
    assert shape["request"] == "capture" and "object field 'view'" in shape["message"]
