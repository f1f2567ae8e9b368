// Mouse navigation on the canvas: drag = rotate, shift-drag = pan, wheel =
// zoom, double-click (or the `r` key) = back to the first view. The maths is camera.js's;
// this module turns pointer events into new views and sends them as drafts.

import { orbit, pan, zoom } from "./camera.js";
import { clone } from "./util.js";

export class Navigation {
  /** `state.view` is the page's view, `state.initialView` the first one. */
  constructor({ canvas, state, inputs, clip }) {
    this.canvas = canvas;
    this.state = state;
    this.inputs = inputs;
    this.clip = clip;
    this.drag = null;
    canvas.addEventListener("pointerdown", (ev) => this._down(ev));
    canvas.addEventListener("pointermove", (ev) => this._move(ev));
    canvas.addEventListener("pointerup", (ev) => this._end(ev));
    canvas.addEventListener("pointercancel", (ev) => this._end(ev));
    canvas.addEventListener("wheel", (ev) => this._wheel(ev), { passive: false });
    canvas.addEventListener("dblclick", () => this.reset());
  }

  get dragging() {
    return Boolean(this.drag);
  }

  _down(ev) {
    if (!this.state.view || ev.button !== 0) return;
    this.drag = { x: ev.clientX, y: ev.clientY, pan: ev.shiftKey };
    this.canvas.setPointerCapture(ev.pointerId);
  }

  _move(ev) {
    const drag = this.drag;
    if (!drag) return;
    const canvas = this.canvas;
    const r = canvas.getBoundingClientRect();
    const k = canvas.height / Math.max(1, r.height); // CSS px -> canvas px
    const dx = (ev.clientX - drag.x) * k;
    const dy = (ev.clientY - drag.y) * k;
    if (dx === 0 && dy === 0) return;
    drag.x = ev.clientX;
    drag.y = ev.clientY;
    const view = this.state.view;
    this.state.view = drag.pan || ev.shiftKey ? pan(view, dx, dy, canvas.height) : orbit(view, dx, dy, canvas.height);
    this.inputs.sendView(true);
  }

  _end(ev) {
    if (!this.drag) return;
    this.drag = null;
    if (this.canvas.hasPointerCapture(ev.pointerId)) this.canvas.releasePointerCapture(ev.pointerId);
  }

  _wheel(ev) {
    if (!this.state.view) return;
    ev.preventDefault();
    this.state.view = zoom(this.state.view, ev.deltaY);
    this.inputs.sendView(true);
  }

  /** Back to the first view: its camera and clip planes, at the render size of now. */
  reset() {
    if (!this.state.initialView) return;
    this.state.view = { ...clone(this.state.initialView), size: this.state.view.size };
    this.clip.setView(this.state.view, true); // the first view's planes on the handles too
    this.inputs.sendView(false);
  }
}
