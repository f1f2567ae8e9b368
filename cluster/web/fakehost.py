"""A stand-in host for developing and testing the page without MPI or GL.

It binds a ROUTER, speaks ``cluster.host.protocol`` (hello, set_view,
set_style, frame, stats), validates documents with ``cluster.style`` exactly
as the real host does, and draws a synthetic picture that depends on the
view and the style: a shaded ball whose octants are tinted by world
position (so rotating changes the image), a silhouette ring of the first
set's width and colour, and one extra small ball per further set.
Not a renderer of the SPEC model; the real service is ``npr-cluster serve``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import simplejpeg
import zmq

from cluster.host import protocol
from cluster.style import Camera, Style, StyleError, View, ViewError

PRESETS = ("plain", "tone", "tone-silhouette", "depth-cue", "illustration")

VOLUME = {
    "name": "fake-ball",
    "shape_zyx": [32, 32, 32],
    "spacing_zyx": [1.0, 1.0, 1.0],
    "dtype": "uint8",
    "value_range": [0.0, 255.0],
    "histogram": [int(v) for v in (1000 * np.exp(-np.linspace(0, 4, 64))).astype(int) + 5],
    "histogram_edges": [float(v) for v in np.linspace(0, 255, 65)],
    "world_size_xyz": [1.0, 1.0, 1.0],
    "dref": 1 / 32,
    "radius": 0.866,
    "brick": 16,
}


def preset_style(name: str) -> Style:
    """Distinct, valid styles for the preset names (stand-ins for the real presets)."""
    base = Style().to_dict()
    s = base["sets"][0]
    if name == "plain":
        s["silhouette"]["enabled"] = s["tone"]["enabled"] = s["specular"]["enabled"] = False
        base["depth_cue"]["enabled"] = False
    elif name == "tone":
        s["silhouette"]["enabled"] = False
    elif name == "tone-silhouette":
        s["silhouette"]["width"] = 0.35
    elif name == "depth-cue":
        base["background"] = [0.1, 0.1, 0.15]
    elif name == "illustration":
        s["silhouette"]["width"] = 0.5
        s["silhouette"]["color"] = [0.6, 0.1, 0.1]
    return Style.from_dict(base)


def draw(view: View, style: Style) -> np.ndarray:
    """The synthetic picture, ``(h, w, 3)`` uint8."""
    cam = Camera.from_view(view)
    w, h = view.size
    half_h = view.ortho_height / 2
    half_w = half_h * w / h
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = 1 - (np.arange(h) + 0.5) / h * 2
    sx, sy = np.meshgrid(xs * half_w, ys * half_h)
    img = np.empty((h, w, 3), np.float32)
    img[:] = style.background
    light = np.asarray(style.light, np.float64)
    light /= np.linalg.norm(light)
    balls = [(np.zeros(3), 0.35)]
    balls += [(np.array([0.3 * i - 0.15, -0.3, 0.2]), 0.12) for i in range(1, len(style.sets))]
    for k, (centre, r) in enumerate(balls):
        rs = style.sets[min(k, len(style.sets) - 1)]
        if not rs.enabled:
            continue
        c_view = cam.rotation @ (centre - cam.center)
        dx, dy = sx - c_view[0], sy - c_view[1]
        d2 = dx * dx + dy * dy
        inside = d2 < r * r
        dz = np.sqrt(np.maximum(r * r - d2, 0))
        n = np.stack([dx, dy, dz], -1) / r
        world = centre + n @ cam.rotation  # view -> world for the ball's surface
        octant = (np.sign(world[..., 0]) * np.sign(world[..., 1]) * np.sign(world[..., 2])) > 0
        tf = np.asarray(rs.transfer.points[-1][1:4], np.float32)
        shade = 0.45 + 0.55 * np.clip(n @ light, 0, 1)
        col = tf * shade[..., None] * np.where(octant, 1.0, 0.7)[..., None]
        if rs.silhouette.enabled:
            ring = n[..., 2] < rs.silhouette.width
            col = np.where(ring[..., None], np.asarray(rs.silhouette.color, np.float32), col)
        img = np.where(inside[..., None], col, img)
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


class FakeHost:
    """ROUTER on ``endpoint`` answering in a thread; use as a context manager."""

    def __init__(self, endpoint: str = "tcp://127.0.0.1:0", delay_s: float = 0.0) -> None:
        self._ctx = zmq.Context()
        self._sock = self._ctx.socket(zmq.ROUTER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.bind(endpoint)
        self.endpoint = self._sock.getsockopt(zmq.LAST_ENDPOINT).decode()
        self.delay_s = delay_s
        self.view = View(size=(128, 128))
        self.style = Style()
        self.version = 1
        self.seq = 0
        self.requests: list[str] = []
        self._clients: set[bytes] = set()
        self._broadcasts: list[tuple[str, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="fake-host", daemon=True)
        self._thread.start()

    def _reply(self, ident: bytes, frames: list[Any]) -> None:
        self._sock.send_multipart([ident, *frames])

    def _serve(self) -> None:
        poller = zmq.Poller()
        poller.register(self._sock, zmq.POLLIN)
        while not self._stop.is_set():
            while self._broadcasts:
                code, message = self._broadcasts.pop(0)
                for ident in self._clients:
                    self._reply(ident, protocol.make_error(None, code, message))
            if not poller.poll(50):
                continue
            ident, *frames = self._sock.recv_multipart()
            self._clients.add(ident)
            try:
                req = protocol.parse_request(frames)
            except protocol.ProtocolError as exc:
                rid = protocol.request_id_of(frames)
                self._reply(ident, protocol.make_error(rid, exc.code, exc.message, exc.field))
                continue
            self.requests.append(req.type)
            self._reply(ident, self._handle(req))

    def _handle(self, req: protocol.Request) -> list[Any]:
        if req.type == protocol.HELLO:
            return protocol.make_reply(
                protocol.HELLO,
                req.id,
                protocol=protocol.PROTOCOL_VERSION,
                server="fake-host",
                workers=0,
                strategy="none",
                volume=VOLUME,
                view=self.view.to_dict(),
                style=self.style.to_dict(),
                version=self.version,
                encodings=list(protocol.ENCODINGS),
            )
        if req.type == protocol.SET_VIEW:
            try:
                doc = req.body["view"]
                self.view = self.view.patch(doc) if req.body["patch"] else View.from_dict(doc)
            except ViewError as exc:
                return protocol.make_error(req.id, protocol.E_BAD_VIEW, str(exc))
            self.version += 1
            return protocol.make_reply(
                protocol.OK, req.id, version=self.version, view=self.view.to_dict()
            )
        if req.type == protocol.SET_STYLE:
            doc = req.body["style"]
            try:
                if isinstance(doc, str):
                    name = doc.split(":", 1)[1]
                    if name not in PRESETS:
                        raise StyleError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
                    self.style = preset_style(name)
                else:
                    self.style = (
                        self.style.patch(doc) if req.body["patch"] else Style.from_dict(doc)
                    )
            except StyleError as exc:
                return protocol.make_error(req.id, protocol.E_BAD_STYLE, str(exc))
            self.version += 1
            return protocol.make_reply(
                protocol.OK, req.id, version=self.version, style=self.style.to_dict()
            )
        if req.type == protocol.FRAME:
            if self.delay_s:
                time.sleep(self.delay_s)
            t0 = time.perf_counter()
            rgb = draw(self.view, self.style)
            t1 = time.perf_counter()
            encoding = req.body["encoding"]
            if encoding == "raw":
                pixels = rgb.tobytes()
            elif encoding == "png":
                import io

                from PIL import Image

                buf = io.BytesIO()
                Image.fromarray(rgb).save(buf, format="PNG")
                pixels = buf.getvalue()
            else:
                pixels = simplejpeg.encode_jpeg(rgb, quality=req.body["quality"], colorspace="RGB")
            t2 = time.perf_counter()
            self.seq += 1
            h, w = rgb.shape[:2]
            header: dict[str, Any] = {
                "id": req.id,
                "version": self.version,
                "seq": self.seq,
                "encoding": encoding,
                "width": w,
                "height": h,
                "shape": [h, w, 3],
                "dtype": "uint8",
                "host_time": time.time(),
                "fps": 0.0,
                "stats": {
                    "render": {"max": t1 - t0, "mean": t1 - t0},
                    "encode": {"max": t2 - t1, "mean": t2 - t1},
                },
            }
            if req.t is not None:
                header["t"] = req.t
            return protocol.make_frame(header, pixels)
        if req.type == protocol.STATS:
            return protocol.make_reply(
                protocol.STATS, req.id, version=self.version, frames=self.seq
            )
        return protocol.make_error(req.id, protocol.E_UNKNOWN_REQUEST, f"fake host: {req.type}")

    def broadcast_error(self, code: str, message: str) -> None:
        """Send an ``error`` with id None to every client seen (as the host
        does for ``worker_failure`` and ``shutdown``)."""
        self._broadcasts.append((code, message))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._sock.close(linger=0)
        self._ctx.term()

    def __enter__(self) -> FakeHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """``python -m cluster.web.fakehost [--bind tcp://127.0.0.1:5555]``: page development."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m cluster.web.fakehost", description=__doc__)
    parser.add_argument("--bind", default=protocol.DEFAULT_BIND)
    parser.add_argument("--delay", type=float, default=0.0, help="seconds added to each frame")
    args = parser.parse_args(argv)
    with FakeHost(args.bind, delay_s=args.delay) as host:
        print(f"fake host listening on {host.endpoint} (Ctrl-C stops)", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
