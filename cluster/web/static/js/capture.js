// Capture: a PNG of the page's current session at a chosen size (up to
// 4096 on the longer side) and number of refinement passes.
//
// The capture is the host's final still of the session's view (at that
// size) and style (with those passes), asked for as a frame of its own
// (docs/protocol.md, `frame` with `view` and `style`): it never comes from
// the stream, so it is never a draft, even when taken in the middle of a
// drag, and the shared view does not change for anyone. It equals
// `npr-cluster render --session` of the session that `__npr.captures` records.

import { clone } from "./util.js";

export const MAX_CAPTURE_SIDE = 4096;
const $ = (id) => document.getElementById(id);

export class Capture {
  /** session(): the page's current session document (null before the hello). */
  constructor({ hooks, status, conn, session }) {
    this.hooks = hooks;
    this.status = status;
    this.conn = conn;
    this.session = session;
    this.nextId = 1;
    this.waiting = new Map(); // id -> the session asked for
    hooks.captures = [];
    $("capture").addEventListener("click", () => this.capture());
  }

  /** A capture is on its way. */
  get busy() {
    return this.waiting.size > 0;
  }

  /** What an empty field stands for (its placeholder): the view's size, the style's passes. */
  setDefaults(view, style) {
    if (view?.size) [$("capture-width").placeholder, $("capture-height").placeholder] = view.size.map(String);
    if (style?.passes) $("capture-passes").placeholder = String(style.passes);
  }

  /** The size and passes asked for (an empty field: the session's), or an Error saying what is wrong. */
  _settings(session) {
    const read = (id, fallback) => ($(id).value.trim() === "" ? fallback : Number($(id).value));
    const w = read("capture-width", session.view.size[0]);
    const h = read("capture-height", session.view.size[1]);
    const passes = read("capture-passes", session.style.passes);
    if (![w, h].every((v) => Number.isInteger(v) && v >= 1)) {
      throw new Error(`the capture size must be whole pixels, at least 1x1; got ${w}x${h}`);
    }
    if (Math.max(w, h) > MAX_CAPTURE_SIDE) {
      throw new Error(`the capture size is at most ${MAX_CAPTURE_SIDE} on the longer side; got ${w}x${h}`);
    }
    if (!(Number.isInteger(passes) && passes >= 1 && passes <= 64)) {
      throw new Error(`the capture passes must be an integer in [1, 64]; got ${passes}`);
    }
    return { size: [w, h], passes };
  }

  /** Ask for a capture of the current session; its id, or null when refused here. */
  capture() {
    const base = this.session();
    if (!base) return null;
    this.setDefaults(base.view, base.style);
    let settings;
    try {
      settings = this._settings(base);
    } catch (err) {
      this.status.showError(err.message, { request: "capture" });
      return null;
    }
    const session = clone(base);
    session.view.size = settings.size;
    session.style.passes = settings.passes;
    const id = this.nextId++;
    if (!this.conn.send({ type: "capture", id, view: session.view, style: session.style })) return null;
    this.waiting.set(id, session);
    this.status.info(`capturing ${settings.size[0]}x${settings.size[1]} ...`);
    return id;
  }

  /** A capture's frame from the gateway ({header, image}): save it as a PNG file. */
  receive({ header, image }) {
    const session = this.waiting.get(header.capture);
    if (!session) return;
    this.waiting.delete(header.capture);
    const name = `capture-${header.width}x${header.height}.png`;
    const blob = new Blob([image], { type: "image/png" });
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = name;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    this.hooks.captures.push({ id: header.capture, session, width: header.width, height: header.height, bytes: image.length, final: header.final, draft: header.draft });
    this.status.info(`captured ${name} (${(image.length / 1024).toFixed(1)} kB)`);
  }

  /** The gateway or host refused a capture (the error line already says why). */
  failed(msg) {
    this.waiting.delete(msg.capture);
  }
}
