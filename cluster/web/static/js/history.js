// Undo and redo over every edit, across panels: a history of the page's
// session (the view's camera and clip planes, the whole style).
//
// The page records its session each time input has settled (no pointer
// held, nothing unanswered, no still pending) and the session differs from
// the entry it is at: a drag, a slider move or a loaded file is one step.
// Undo and redo load an earlier or later entry as a session (the gateway
// applies it whole); the render size is not part of the history (it follows
// the window), nor is a time series' step (playback moves it), so an undo
// keeps the current ones. A new edit after an undo
// drops the entries after it. Ctrl+Z undoes, Ctrl+Shift+Z and Ctrl+Y redo
// (Cmd on a Mac), except in a text field, whose own undo they are.

export const HISTORY_LIMIT = 100;
const POLL_MS = 100;

/** JSON with sorted keys: the same document, whatever order its keys came in. */
export function canonical(value) {
  if (Array.isArray(value)) return `[${value.map(canonical).join(",")}]`;
  if (value && typeof value === "object") {
    return `{${Object.keys(value)
      .sort()
      .map((k) => `${JSON.stringify(k)}:${canonical(value[k])}`)
      .join(",")}}`;
  }
  return JSON.stringify(value);
}

function entryOf(parts) {
  const view = { ...parts.view };
  delete view.size;
  delete view.time;
  return { view, style: parts.style, key: canonical({ view, style: parts.style }) };
}

export class History {
  /** current(): {view, style} of the page now (null before the hello);
   * settled(): input has settled; apply(entry): load {view, style}. */
  constructor({ hooks, current, settled, apply, limit = HISTORY_LIMIT }) {
    this.hooks = hooks;
    this.current = current;
    this.settled = settled;
    this.apply = apply;
    this.limit = limit;
    this.entries = [];
    this.index = -1;
    this.applying = false;
    setInterval(() => this.record(), POLL_MS);
    window.addEventListener("keydown", (ev) => this._key(ev));
    this._publish();
  }

  /** A new connection's first state starts a fresh history. */
  reset() {
    this.entries = [];
    this.index = -1;
    this.applying = false;
    this.record();
  }

  /** Take the page's session as a new step if it settled on something new
   * (`force`: settled or not, e.g. an undo pressed right after an edit). */
  record(force = false) {
    if (this.applying) return false; // an undo or redo is on its way
    const parts = this.current();
    if (!parts || (!force && !this.settled())) return false;
    const entry = entryOf(parts);
    if (this.index >= 0 && this.entries[this.index].key === entry.key) return false;
    this.entries.splice(this.index + 1);
    this.entries.push(entry);
    if (this.entries.length > this.limit) this.entries.shift();
    this.index = this.entries.length - 1;
    this._publish();
    return true;
  }

  /** The page's settled session is the entry the history is at (taken now if it was not). */
  taken() {
    this.record();
    const parts = this.current();
    if (!parts || this.applying || !this.settled() || this.index < 0) return false;
    return this.entries[this.index].key === entryOf(parts).key;
  }

  get canUndo() {
    return this.index > 0;
  }

  get canRedo() {
    return this.index < this.entries.length - 1;
  }

  undo() {
    this.record(true);
    if (!this.canUndo) return false;
    this.index -= 1;
    this._go();
    return true;
  }

  redo() {
    this.record(true);
    if (!this.canRedo) return false;
    this.index += 1;
    this._go();
    return true;
  }

  _go() {
    const { view, style } = this.entries[this.index];
    this.applying = this.apply({ view, style }) !== false;
    this._publish();
  }

  /** The gateway answered the undo or redo (applied or refused): recording resumes. */
  applied() {
    this.applying = false;
  }

  _publish() {
    this.hooks.history = { index: this.index, length: this.entries.length };
    const undo = document.getElementById("undo");
    const redo = document.getElementById("redo");
    if (undo) undo.disabled = !this.canUndo;
    if (redo) redo.disabled = !this.canRedo;
  }

  _key(ev) {
    if (!(ev.ctrlKey || ev.metaKey) || ev.altKey) return;
    const t = ev.target;
    if (t && (t.isContentEditable || (t.tagName === "INPUT" && /^(text|number|search)$/.test(t.type)) || t.tagName === "TEXTAREA")) return;
    const key = ev.key.toLowerCase();
    if (key === "z" && !ev.shiftKey) {
      ev.preventDefault();
      this.undo();
    } else if ((key === "z" && ev.shiftKey) || key === "y") {
      ev.preventDefault();
      this.redo();
    }
  }
}
