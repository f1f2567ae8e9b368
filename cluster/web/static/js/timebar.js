// The time bar of a time series: a slider over the steps, play / pause, the
// rate (steps per second), loop, the mode (every step, or real time, which
// skips late steps) and a readout of the step on screen. Shown only when the
// hello's volume has more than one step.
//
// The readout and the slider follow each frame's `step` header (what is
// shown), never the slider itself; while the slider is held it stays where
// the pointer puts it. Moving the slider seeks: a view merge patch
// {"time": t}, drafts while it moves and coalesced like every view edit.
// The buttons send "play" messages ({playing, rate?, loop?, mode?}); the
// gateway answers each with "playback" (the host's state, `reply` true), and
// sends one too when another client or the end of a series played without
// loop changed it. The controls show the host's state once every play sent
// is answered (an older answer never undoes a newer click); a refused one (a
// rate out of range) puts them back.

const $ = (id) => document.getElementById(id);
/** Steps shown, kept in window.__npr.steps for the tests. */
const STEPS_KEPT = 500;

/** A physical time as the readout shows it (six significant digits). */
export function formatTime(t) {
  return typeof t === "number" && Number.isFinite(t) ? String(Number(t.toPrecision(6))) : "?";
}

/** "step i / T-1 · t = times[i]" */
export function readout(step, times) {
  return `step ${step} / ${times.length - 1} \u00b7 t = ${formatTime(times[step])}`;
}

export class TimeBar {
  /** `state` is the page's documents ({view, ...}); `inputs` sends the seek. */
  constructor({ hooks, conn, inputs, state }) {
    this.hooks = hooks;
    this.conn = conn;
    this.inputs = inputs;
    this.state = state;
    this.bar = $("timebar");
    this.slider = $("time-slider");
    this.playButton = $("time-play");
    this.rate = $("time-rate");
    this.loop = $("time-loop");
    this.mode = $("time-mode");
    this.text = $("time-readout");
    this.times = [0];
    this.playback = null; // the host's playback state, as last heard
    this.held = false; // a pointer holds the slider
    this.unanswered = 0; // play messages sent, not answered yet
    hooks.steps = [];
    hooks.playback = null;
    hooks.timebar = { shown: false, steps: 1 };
    const slider = this.slider;
    slider.addEventListener("pointerdown", () => (this.held = true));
    window.addEventListener("pointerup", () => (this.held = false));
    window.addEventListener("pointercancel", () => (this.held = false));
    slider.addEventListener("input", () => this.seek(true));
    slider.addEventListener("change", () => this.seek(false));
    this.playButton.addEventListener("click", () => this.toggle());
    this.rate.addEventListener("change", () => this.send({ rate: Number(this.rate.value) }));
    this.loop.addEventListener("change", () => this.send({ loop: this.loop.checked }));
    this.mode.addEventListener("change", () => this.send({ mode: this.mode.value }));
  }

  /** The served volume is a time series. */
  get series() {
    return this.times.length > 1;
  }

  /** A hello: the volume's steps and times, the host's playback and view. */
  setVolume(volume, playback, view) {
    this.reset();
    const steps = Math.max(1, Number(volume?.steps) || 1);
    const times = Array.isArray(volume?.times) && volume.times.length === steps ? volume.times : null;
    this.times = times ?? Array.from({ length: steps }, (_, i) => i);
    this.bar.hidden = !this.series;
    this.slider.max = String(steps - 1);
    this.hooks.timebar = { shown: this.series, steps };
    this.onPlayback(playback);
    this.showStep(view?.time ?? 0);
  }

  /** The host's playback state: the hello's, or a "playback" message (`reply`:
   * the answer to one of this page's play messages). */
  onPlayback(playback, reply = false) {
    if (reply) this.unanswered = Math.max(0, this.unanswered - 1);
    if (!playback) return;
    this.playback = playback;
    this.hooks.playback = playback;
    if (!this.unanswered) this._controls();
  }

  /** The host refused a play message: the controls show its state again. */
  refused() {
    this.unanswered = Math.max(0, this.unanswered - 1);
    if (!this.unanswered) this._controls(true);
  }

  /** A new connection: what was sent on the old one is not answered there. */
  reset() {
    this.unanswered = 0;
  }

  /** Play or pause (the button, the space key); false when nothing was sent. */
  toggle() {
    if (!this.series) return false;
    return this.send({ playing: !this.playback?.playing });
  }

  /** One "play" message; `playing` stays as it is unless given. */
  send(fields) {
    if (!this.series) return false;
    const playing = fields.playing ?? Boolean(this.playback?.playing);
    const sent = this.conn.send({ type: "play", ...fields, playing });
    if (sent) this.unanswered += 1;
    return sent;
  }

  /** The slider moved (`draft`: still moving): seek to its step. */
  seek(draft) {
    if (!this.series || !this.state.view) return;
    this.inputs.sendViewPatch({ time: Number(this.slider.value) }, draft);
  }

  /** A frame is on screen: its step is what the readout and the slider show. */
  shown(header) {
    const step = Number.isInteger(header.step) ? header.step : 0;
    const steps = this.hooks.steps;
    steps.push(step);
    if (steps.length > STEPS_KEPT) steps.shift();
    // The page's view (saved in sessions, captured) has the step on screen.
    if (this.state.view) this.state.view.time = step;
    this.showStep(step);
  }

  showStep(step) {
    if (!this.series) return;
    this.text.textContent = readout(step, this.times);
    if (!this.held) this.slider.value = String(step);
  }

  /** The controls show the host's state (a focused rate field keeps what is typed, unless `force`). */
  _controls(force = false) {
    const p = this.playback;
    if (!p) return;
    this.playButton.textContent = p.playing ? "pause" : "play";
    this.playButton.setAttribute("aria-pressed", String(Boolean(p.playing)));
    if (force || document.activeElement !== this.rate) this.rate.value = String(p.rate);
    this.loop.checked = Boolean(p.loop);
    this.mode.value = p.mode;
  }
}
