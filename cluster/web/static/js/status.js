// The status line and the error line: connection state, frame info, per-stage
// timings, and errors (shown, never swallowed; also kept in the test hooks).

const $ = (id) => document.getElementById(id);

/** Milliseconds as the status line writes them. */
export const fmtMs = (v) => (v === null || v === undefined ? "-" : v < 10 ? v.toFixed(1) : v.toFixed(0));

export class Status {
  constructor(hooks) {
    this.hooks = hooks;
    $("error").addEventListener("click", () => this.clearError());
  }

  /** The connection state (`connecting`, `open`, `reconnecting`, ...) and its text. */
  setConn(state, text = state) {
    this.hooks.state = state;
    this.hooks.connected = state === "open";
    const el = $("conn");
    el.textContent = text;
    el.className = `conn ${state}`;
  }

  showError(message, detail = {}) {
    const entry = { message, ...detail, at: Date.now() };
    this.hooks.errors.push(entry);
    this.hooks.lastError = entry;
    const el = $("error");
    el.textContent = detail.request ? `${detail.request}: ${message}` : message;
    el.hidden = false;
    console.error("npr-cluster:", message, detail);
  }

  clearError() {
    $("error").hidden = true;
  }

  /** The frame-info field: the frame's size and bytes, or a message from the gateway. */
  info(text) {
    $("frame-info").textContent = text;
  }

  /** The per-stage timings of a frame (seconds in, milliseconds shown). */
  timings(stats) {
    const parts = [];
    for (const [stage, value] of Object.entries(stats || {})) {
      if (stage.includes("bytes")) continue; // sizes, not times
      const v = value && typeof value === "object" ? value.max : value;
      if (typeof v === "number") parts.push(`${stage} ${fmtMs(v * 1000)}`);
    }
    $("timings").textContent = parts.length ? `ms: ${parts.join(" · ")}` : "";
  }

  /** The service's start-up state (`progress` messages: preparing, loading,
   * compiling, with the fraction done), over the image and in the status line;
   * `null` (the hello of a ready service) hides it. */
  progress(p) {
    const box = $("startup");
    this.hooks.progress = p;
    if (!p) {
      box.hidden = true;
      return;
    }
    if (!this.hooks.progressStates.includes(p.state)) this.hooks.progressStates.push(p.state);
    // Workers' states count in words ("1 of 2 workers"); the volume's preparation in percent.
    const counted = p.state === "loading" || p.state === "compiling";
    const pct = typeof p.fraction === "number" && !counted ? ` ${Math.round(p.fraction * 100)}%` : "";
    const text = `${p.message || p.state}${pct}`;
    $("startup-text").textContent = `the service is starting: ${text}`;
    const bar = $("startup-bar");
    if (typeof p.fraction === "number") bar.value = p.fraction;
    else bar.removeAttribute("value"); // indeterminate
    box.hidden = false;
    this.setConn("starting", p.state);
    this.info(text);
  }
}
