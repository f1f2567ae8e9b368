// Keyboard shortcuts and the help overlay that lists them.
//
// Each shortcut names a function of the page's `actions` object (main.js
// fills it: the layout's, the navigation's, the history's, the capture's);
// one whose action is missing is listed as not available. Letter keys are
// ignored while typing in a text or number field or a menu; a key another
// handler has already taken (defaultPrevented) is left alone. `?` opens and
// closes the overlay; Escape closes it.

const $ = (id) => document.getElementById(id);

/** Every shortcut: what the user presses, what it does, which action runs. */
export const SHORTCUTS = [
  { keys: ["r"], label: "r", what: "reset the view (the first camera; keeps the render size)", action: "resetView" },
  { keys: ["s"], label: "s", what: "hide or show the panels", action: "toggleSidebar" },
  { keys: ["c"], label: "c", what: "capture a PNG (the full-quality still, at the capture size)", action: "capture" },
  { keys: [" "], label: "Space", what: "play or pause a time series", action: "togglePlay" },
  { keys: ["ctrl+z"], label: "Ctrl+Z", what: "undo", action: "undo" },
  { keys: ["ctrl+shift+z", "ctrl+y"], label: "Ctrl+Shift+Z, Ctrl+Y", what: "redo", action: "redo" },
  { keys: ["?"], label: "?", what: "this help", action: "help" },
  { keys: ["escape"], label: "Esc", what: "close this help", action: "closeHelp" },
];

/** Mouse gestures on the image, listed in the overlay too. */
const GESTURES = [
  ["drag", "rotate about the view's centre"],
  ["Shift+drag", "pan"],
  ["wheel", "zoom"],
  ["double-click", "reset the view"],
];

/** The shortcut name of a key event: "ctrl+shift+z", "r", "?". */
export function keyName(ev) {
  const key = ev.key.toLowerCase();
  if (key === "?") return "?"; // Shift is how it is typed, not a modifier here
  const mods = [];
  if (ev.ctrlKey || ev.metaKey) mods.push("ctrl");
  if (ev.altKey) mods.push("alt");
  if (ev.shiftKey && key.length === 1) mods.push("shift");
  return [...mods, key].join("+");
}

/** Space presses a focused button, ticks a box, opens a menu: the control's, not ours. */
function activates(target) {
  if (!target || !target.tagName) return false;
  if (["BUTTON", "SUMMARY", "SELECT"].includes(target.tagName)) return true;
  return target.tagName === "INPUT" && /^(checkbox|radio|button|submit|reset|file|color)$/.test(target.type);
}

function typing(target) {
  if (!target || !target.tagName) return false;
  if (target.isContentEditable || target.tagName === "TEXTAREA" || target.tagName === "SELECT") return true;
  return target.tagName === "INPUT" && !/^(range|checkbox|radio|button|color|file)$/.test(target.type);
}

export class Shortcuts {
  constructor({ actions, hooks }) {
    this.actions = actions;
    this.hooks = hooks;
    this.overlay = $("help");
    actions.help = actions.help || (() => this.toggleHelp());
    actions.closeHelp = actions.closeHelp || (() => this.toggleHelp(false));
    $("help-button").addEventListener("click", () => this.toggleHelp());
    $("help-close").addEventListener("click", () => this.toggleHelp(false));
    this.overlay.addEventListener("click", (ev) => {
      if (ev.target === this.overlay) this.toggleHelp(false); // a click beside the card
    });
    window.addEventListener("keydown", (ev) => this._key(ev));
    this.hooks.shortcuts = SHORTCUTS.map((s) => ({ label: s.label, action: s.action }));
  }

  get helpOpen() {
    return !this.overlay.hidden;
  }

  toggleHelp(open = !this.helpOpen) {
    if (open) this._renderHelp();
    this.overlay.hidden = !open;
    this.hooks.helpOpen = open;
  }

  _key(ev) {
    if (ev.defaultPrevented || ev.repeat) return;
    const name = keyName(ev);
    const shortcut = SHORTCUTS.find((s) => s.keys.includes(name));
    if (!shortcut) return;
    const plain = !name.includes("+") && name !== "escape";
    if (typing(ev.target) && (plain || name.startsWith("ctrl+"))) return; // the field's own keys
    if (name === " " && activates(ev.target)) return;
    if (name === "escape" && !this.helpOpen) return;
    const action = this.actions[shortcut.action];
    if (typeof action !== "function") return;
    ev.preventDefault();
    action();
  }

  _renderHelp() {
    const rows = SHORTCUTS.map((s) => {
      const tr = document.createElement("tr");
      const available = typeof this.actions[s.action] === "function";
      const key = document.createElement("td");
      const kbd = document.createElement("kbd");
      kbd.textContent = s.label;
      key.append(kbd);
      const what = document.createElement("td");
      what.textContent = available ? s.what : `${s.what} (not available on this page)`;
      tr.append(key, what);
      tr.dataset.action = s.action;
      if (!available) tr.className = "unavailable";
      return tr;
    });
    for (const [gesture, what] of GESTURES) {
      const tr = document.createElement("tr");
      tr.innerHTML = "<td></td><td></td>";
      tr.children[0].textContent = gesture;
      tr.children[1].textContent = what;
      rows.push(tr);
    }
    $("help-table").replaceChildren(...rows);
  }
}
