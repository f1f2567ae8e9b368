// Frames from the gateway: parse, decode and draw them on the canvas, ack
// each one; the input-to-display latency samples, fps and the frame's quality
// in the status line.
//
// Streaming: the gateway sends at most one frame at a time and waits for our
// ack; if a frame still arrives while the previous one is being decoded,
// only the newest is kept (stale ones are dropped, never queued).
//
// Quality: each frame's header says what it is (the gateway fills it in from
// the host's): a "draft" (the host's reduced grid and coarser spacing) or a
// "still" pass k of N (the host refines the still in passes and pushes each
// one). The status line shows it ("draft 1/4 · s2", "still 3/4"); a draft
// smaller than the view is drawn scaled up to the canvas, which always has
// the view's true size.
//
// Latency: a frame's `input_t` is the page clock time of the oldest input it
// shows; the page measures now - input_t once the frame is drawn, shows
// p50/p95 over its last 200 frames and reports new samples once a second.

import { fmtMs } from "./status.js";
import { fnv1a, percentile } from "./util.js";

const LATENCY_WINDOW = 200;
const REPORT_MS = 1000;
const FPS_WINDOW_MS = 2000;
const $ = (id) => document.getElementById(id);

export class FrameView {
  /** onHandled(n): the page's inputs up to n are on screen; pointerBusy(): a
   * pointer is held (recorded with each frame's quality for the tests);
   * onShown(header): a frame is on screen (its `step`, for the time bar). */
  constructor({ canvas, hooks, status, conn, onHandled, pointerBusy, onShown = () => {} }) {
    this.canvas = canvas;
    this.ctx2d = canvas.getContext("2d");
    this.hooks = hooks;
    this.status = status;
    this.conn = conn;
    this.onHandled = onHandled;
    this.pointerBusy = pointerBusy;
    this.onShown = onShown;
    this.decoding = false;
    this.waiting = null; // newest frame that arrived while decoding
    this.shownVersion = -Infinity; // state version of the frame on screen (this connection)
    this.shownAt = [];
    this.latencies = [];
    this.unreported = [];
    setInterval(() => this._report(), REPORT_MS);
  }

  /** A frame is being decoded or waits for it. */
  get busy() {
    return this.decoding || Boolean(this.waiting);
  }

  /** A new connection: versions start afresh (a restarted service counts from the beginning). */
  reset() {
    this.shownVersion = -Infinity;
  }

  /** The connection closed: a frame waiting for the decoder is not acked there any more. */
  dropWaiting() {
    this.waiting = null;
  }

  /** One binary message from the gateway. */
  receive(buffer) {
    if (this.decoding) {
      if (this.waiting) {
        this.hooks.framesDropped += 1;
        this._ack(this.waiting.header);
      }
      this.waiting = parseFrame(buffer);
      return;
    }
    this._show(parseFrame(buffer));
  }

  _ack(header) {
    this.conn.send({ type: "ack", seq: header.seq });
  }

  async _show({ header, image }) {
    const hooks = this.hooks;
    if (header.version < this.shownVersion) {
      hooks.framesDropped += 1; // an older state than the one on screen
      this._ack(header);
      return;
    }
    this.decoding = true;
    try {
      const type = header.encoding === "png" ? "image/png" : "image/jpeg";
      const bitmap = await createImageBitmap(new Blob([image], { type }));
      // The canvas has the view's true size; a small draft is scaled up to it.
      const w = header.true_width || bitmap.width;
      const h = header.true_height || bitmap.height;
      const canvas = this.canvas;
      if (canvas.width !== w || canvas.height !== h) {
        canvas.width = w;
        canvas.height = h;
      }
      // Smooth (not blocky) scaling of a small draft up to the view's size.
      this.ctx2d.imageSmoothingEnabled = true;
      this.ctx2d.imageSmoothingQuality = "high";
      hooks.smoothing = this.ctx2d.imageSmoothingQuality;
      this.ctx2d.drawImage(bitmap, 0, 0, w, h);
      bitmap.close();
      const now = performance.now();
      hooks.frameCount += 1;
      hooks.lastFrameHash = fnv1a(image);
      hooks.lastFrame = header;
      this.onShown(header);
      this.shownVersion = header.version;
      hooks.stateVersion = Math.max(hooks.stateVersion ?? 0, header.version ?? 0);
      if (header.draft) hooks.drafts += 1;
      else hooks.stills += 1;
      this._showQuality(header);
      if (typeof header.input_t === "number") this._addLatency(now - header.input_t);
      this._countFps(now);
      $("version").textContent = `v ${header.version}`;
      const sent = header.width !== w || header.height !== h ? ` (sent ${header.width}x${header.height})` : "";
      const enc = header.encoding === "png" ? "png" : `q${header.quality}`;
      this.status.info(`${w}x${h}${sent} · ${(header.bytes / 1024).toFixed(1)} kB · ${enc}${header.draft ? " draft" : ""}`);
      this.status.timings(header.stats);
    } catch (err) {
      this.status.showError(`could not decode frame ${header.seq}: ${err}`);
    } finally {
      this.decoding = false;
      this.onHandled(header.input_n);
      this._ack(header);
    }
    if (this.waiting) {
      const next = this.waiting;
      this.waiting = null;
      this._show(next);
    }
  }

  /** The frame's quality in the status line, and in the test hooks' log. */
  _showQuality(header) {
    const label = header.label || (header.draft ? "draft" : "still");
    const el = $("quality");
    el.textContent = label;
    el.className = `quality ${header.draft ? "draft" : "still"}`;
    const qualities = this.hooks.qualities;
    qualities.push({
      label,
      kind: header.draft ? "draft" : "still",
      busy: Boolean(this.pointerBusy()),
      jpeg: header.encoding === "png" ? null : header.quality, // the host's choice per draft size
      width: header.width, // as sent (a draft's reduced grid)
      height: header.height,
    });
    if (qualities.length > 500) qualities.shift();
  }

  _addLatency(ms) {
    const lat = this.latencies;
    lat.push(ms);
    this.unreported.push(Math.round(ms * 100) / 100);
    if (lat.length > LATENCY_WINDOW) lat.shift();
    const latency = { p50: percentile(lat, 50), p95: percentile(lat, 95), count: lat.length };
    this.hooks.latency = latency;
    $("latency").textContent = `latency p50 ${fmtMs(latency.p50)} / p95 ${fmtMs(latency.p95)} ms`;
  }

  _countFps(now) {
    const shownAt = this.shownAt;
    shownAt.push(now);
    while (shownAt.length && now - shownAt[0] > FPS_WINDOW_MS) shownAt.shift();
    this.hooks.fps = shownAt.length > 1 ? ((shownAt.length - 1) * 1000) / (now - shownAt[0]) : 0;
    $("fps").textContent = `${this.hooks.fps.toFixed(1)} fps`;
  }

  /** New latency samples to the gateway (its /metrics), once a second. */
  _report() {
    if (this.unreported.length && this.conn.open) {
      this.conn.send({ type: "latency", samples: this.unreported });
      this.unreported = [];
    }
  }

  /** Pixel statistics of the canvas (for "is it blank?" checks). */
  pixelStats() {
    const c = this.canvas;
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let sum = 0;
    let sum2 = 0;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 4) {
      const g = (d[i] + d[i + 1] + d[i + 2]) / 3;
      sum += g;
      sum2 += g * g;
      if (seen.size < 4096) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    }
    const n = d.length / 4;
    const mean = sum / n;
    return { mean, std: Math.sqrt(Math.max(0, sum2 / n - mean * mean)), distinct: seen.size, width: c.width, height: c.height };
  }
}

/** `<u32 header length><JSON header><image file>` -> {header, image}. */
export function parseFrame(buffer) {
  const n = new DataView(buffer).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, n)));
  return { header, image: new Uint8Array(buffer, 4 + n) };
}
