// The page's inputs to the gateway: view changes (whole documents or merge
// patches), style edits, and one full-quality "still" request 300 ms after
// the last draft input. Counts the inputs the gateway has answered (a frame
// that shows them, or "done").

import { clone } from "./util.js";

/** Quiet time after a draft input before the page asks for the still. */
export const STILL_DELAY_MS = 300;

export class Inputs {
  /** `state` is the page's shared documents ({view, ...}); `clip` the clip panel. */
  constructor({ state, hooks, conn, clip }) {
    this.state = state;
    this.hooks = hooks;
    this.conn = conn;
    this.clip = clip;
    this.stillTimer = null;
    this.lastStyleSent = 0; // id of the newest style edit sent (echoed as `sid`)
    this.handledN = 0;
  }

  /** The still timer runs: more input may follow. */
  get stillPending() {
    return Boolean(this.stillTimer);
  }

  /** Some input sent is not answered yet. */
  get unanswered() {
    return this.hooks.sentN > this.hooks.handledN;
  }

  /** After any draft input: one full-quality frame once input pauses. */
  scheduleStill() {
    clearTimeout(this.stillTimer);
    this.stillTimer = setTimeout(() => {
      this.stillTimer = null;
      this.conn.send({ type: "still" });
    }, STILL_DELAY_MS);
  }

  /** The gateway answered the page's inputs up to n. */
  markHandled(n) {
    if (typeof n === "number" && n > this.handledN) this.handledN = n;
    this.hooks.handledN = this.handledN;
  }

  /** A new connection: inputs sent on the old one are lost with it. */
  resetHandled(n) {
    this.handledN = n;
    this.hooks.handledN = n;
  }

  /** Send the page's whole view (`state.view`). Of a time series, every field but
   * `time`, as a merge patch: playback moves the step, and a drag must not seek. */
  sendView(draft) {
    const view = this.state.view;
    this.hooks.view = view;
    this.clip.setView(view);
    if ((this.hooks.hello?.volume?.steps ?? 1) > 1) {
      const rest = { ...view };
      delete rest.time;
      this.conn.send({ type: "view", view: rest, patch: true, t: performance.now(), draft });
    } else {
      this.conn.send({ type: "view", view, t: performance.now(), draft });
    }
    if (draft) this.scheduleStill();
  }

  /** A merge patch over the view (the clip panel's planes). */
  sendViewPatch(patch, draft) {
    this.state.view = { ...this.state.view, ...patch };
    this.hooks.view = this.state.view;
    this.conn.send({ type: "view", view: patch, patch: true, t: performance.now(), draft });
    if (draft) this.scheduleStill();
  }

  sendStyle(style, draft, patch = false) {
    this.lastStyleSent += 1;
    this.conn.send({ type: "style", style, patch, t: performance.now(), draft, sid: this.lastStyleSent });
    if (draft) this.scheduleStill();
  }

  sendPreset(name) {
    this.conn.send({ type: "preset", name, t: performance.now() });
  }

  /** True when an accepted style with this `sid` is the newest edit sent. */
  isNewestEdit(sid) {
    return sid === this.lastStyleSent;
  }

  /** The host refused a style: replies to edits already on their way are stale. */
  dropEditsInFlight() {
    this.lastStyleSent += 1;
  }

  /** The host refused a view: back to the last accepted one, on the handles too. */
  restoreView() {
    const state = this.state;
    if (!state.acceptedView) return;
    state.view = clone(state.acceptedView);
    this.hooks.view = state.view;
    this.clip.setView(state.view, true);
  }
}
