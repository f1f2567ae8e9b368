// Other clients' changes. The state is shared (last writer wins). When the
// gateway sees a version this page did not produce it sends a "state" message
// with the host's view and style; the page applies it once input has settled
// (no pointer held anywhere on the page, no input in flight, no still
// pending), and only the parts (view, style) this page has not changed since.

export class OtherClients {
  /** inputBusy(): the page's own input is under way (besides a held pointer);
   * applyStyle(style) / applyView(view) take another client's part. */
  constructor({ hooks, settleMs, inputBusy, applyStyle, applyView }) {
    this.hooks = hooks;
    this.settleMs = settleMs;
    this.inputBusy = inputBusy;
    this.applyStyle = applyStyle;
    this.applyView = applyView;
    this.pending = null; // newest "state" from the gateway not applied yet
    this.timer = null;
    this.ownStyleVersion = 0; // version of this page's newest accepted style edit
    this.ownViewVersion = 0; // ... and view change
    const down = new Set(); // pointers held anywhere on the page: the canvas, a slider, a point
    this.pointersDown = down;
    window.addEventListener("pointerdown", (ev) => down.add(ev.pointerId), true);
    window.addEventListener("pointerup", (ev) => down.delete(ev.pointerId), true);
    window.addEventListener("pointercancel", (ev) => down.delete(ev.pointerId), true);
    // A release outside the window is never seen: a move without buttons ends it.
    window.addEventListener("pointermove", (ev) => ev.buttons === 0 && down.delete(ev.pointerId), true);
    window.addEventListener("blur", () => down.clear());
  }

  get pointerHeld() {
    return this.pointersDown.size > 0;
  }

  /** Another client's state waits for input to settle. */
  get statePending() {
    return Boolean(this.pending);
  }

  /** A hello: nothing pending, and both parts are this page's as of `version`. */
  reset(version) {
    this.pending = null;
    this.ownStyleVersion = this.ownViewVersion = version;
  }

  /** The host accepted this page's style edit (reply version). */
  ownStyle(version) {
    this.ownStyleVersion = Math.max(this.ownStyleVersion, version ?? 0);
  }

  /** The host accepted this page's view change (reply version). */
  ownView(version) {
    this.ownViewVersion = Math.max(this.ownViewVersion, version ?? 0);
  }

  /** A "state" message from the gateway. */
  receive(msg) {
    this.pending = msg;
    this.applyWhenSettled();
  }

  applyWhenSettled() {
    if (!this.pending || this.timer) return;
    if (this.pointerHeld || this.inputBusy()) {
      this.hooks.stateDeferrals += 1;
      this.timer = setTimeout(() => {
        this.timer = null;
        this.applyWhenSettled();
      }, this.settleMs);
      return;
    }
    const msg = this.pending;
    this.pending = null;
    const version = msg.version ?? 0;
    this.hooks.stateVersion = Math.max(this.hooks.stateVersion ?? 0, version);
    let applied = false;
    // A part this page changed after that version is newer than the message.
    if (msg.style && version >= this.ownStyleVersion) {
      this.applyStyle(msg.style);
      applied = true;
    }
    if (msg.view && version >= this.ownViewVersion) {
      this.applyView(msg.view);
      applied = true;
    }
    if (applied) this.hooks.external += 1;
  }
}
