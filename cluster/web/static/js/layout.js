// The page's layout: the image takes the space the sidebar leaves; the
// sidebar's panels collapse (click a legend) and the sidebar hides
// altogether (the header's "panels" button, or the key in shortcuts.js).
//
// Render size: the stage (the image's box) in CSS pixels times
// devicePixelRatio, scaled down to fit the "render size up to" setting on
// the longer side (default 1024; at most the host's 4096). `onSize(size)` is
// called 200 ms after the stage last changed size (window resize, sidebar
// shown or hidden, a panel's scroll bar), and main.js sends it as the view's
// `size`; `?size=WxH` in the URL fixes the size instead. Whatever the
// canvas's pixel size (frames.js sets it to each frame's true size), it is
// drawn as large as fits in the stage, aspect kept.
//
// Remembered in localStorage: the sidebar hidden or shown, collapsed panels,
// the size setting.

import { clamp } from "./util.js";

export const RESIZE_DEBOUNCE_MS = 200;
export const DEFAULT_MAX_SIZE = 1024;
/** The host's largest image side (docs/protocol.md, Limits). */
export const HOST_MAX_SIDE = 4096;
const MIN_MAX_SIZE = 64;
const STORE = "npr-cluster.layout";
const $ = (id) => document.getElementById(id);

/** [W, H] device pixels of a `cssW` x `cssH` box at `dpr`, the longer side at most `cap`. */
export function renderSize(cssW, cssH, dpr, cap) {
  const w = Math.max(1, cssW * dpr);
  const h = Math.max(1, cssH * dpr);
  const k = Math.min(1, cap / Math.max(w, h));
  return [clamp(Math.round(w * k), 1, HOST_MAX_SIDE), clamp(Math.round(h * k), 1, HOST_MAX_SIDE)];
}

function load() {
  try {
    return JSON.parse(localStorage.getItem(STORE)) || {};
  } catch {
    return {};
  }
}

export class Layout {
  /** onSize([w, h]): the render size the stage wants now (debounced); `fixed`: the URL's size. */
  constructor({ hooks, onSize, fixed = null }) {
    this.hooks = hooks;
    this.onSize = onSize;
    this.fixed = fixed;
    this.stage = $("stage");
    this.canvas = $("view");
    this.timer = null;
    this.saved = load();
    this.maxInput = $("max-size");
    this.maxSize = clamp(Number(this.saved.maxSize) || DEFAULT_MAX_SIZE, MIN_MAX_SIZE, HOST_MAX_SIDE);
    this.maxInput.value = this.maxSize;
    this.maxInput.addEventListener("change", () => this._setMax());
    $("sidebar-toggle").addEventListener("click", () => this.toggleSidebar());
    this._setSidebar(!this.saved.sidebarHidden);
    this._collapsible();
    new ResizeObserver(() => this._resized()).observe(this.stage);
    // frames.js gives the canvas each frame's size: draw it as large as fits.
    new MutationObserver(() => this.fit()).observe(this.canvas, { attributes: true, attributeFilter: ["width", "height"] });
    this.hooks.layout = { sidebar: this.sidebarShown, maxSize: this.maxSize, wanted: this.wanted(), sizesSent: 0 };
    this.fit();
  }

  get sidebarShown() {
    return !document.body.classList.contains("sidebar-hidden");
  }

  /** The render size for the stage as it is now (the URL's, when it has one). */
  wanted() {
    if (this.fixed) return [...this.fixed];
    const r = this.stage.getBoundingClientRect();
    return renderSize(r.width, r.height, window.devicePixelRatio || 1, this.maxSize);
  }

  toggleSidebar() {
    this._setSidebar(!this.sidebarShown);
  }

  /** The canvas as large as fits in the stage, its aspect kept (CSS size only). */
  fit() {
    const r = this.stage.getBoundingClientRect();
    const aspect = this.canvas.width / Math.max(1, this.canvas.height);
    const w = Math.max(1, Math.min(r.width, r.height * aspect));
    this.canvas.style.width = `${Math.floor(w)}px`;
    this.canvas.style.height = `${Math.floor(w / aspect)}px`;
  }

  _resized() {
    this.fit();
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this._send(), RESIZE_DEBOUNCE_MS);
  }

  _send() {
    this.timer = null;
    const size = this.wanted();
    this.hooks.layout.wanted = size;
    if (!this.fixed && this.onSize(size)) this.hooks.layout.sizesSent += 1;
  }

  _setMax() {
    const v = Math.round(Number(this.maxInput.value));
    if (!Number.isFinite(v) || v < MIN_MAX_SIZE || v > HOST_MAX_SIDE) {
      this.maxInput.value = this.maxSize; // out of range: keep the last good one
      return;
    }
    this.maxSize = v;
    this.hooks.layout.maxSize = v;
    this._save({ maxSize: v });
    this._send();
  }

  _setSidebar(shown) {
    document.body.classList.toggle("sidebar-hidden", !shown);
    const button = $("sidebar-toggle");
    button.setAttribute("aria-pressed", String(shown));
    button.title = shown ? "hide the panels (s)" : "show the panels (s)";
    if (this.hooks.layout) this.hooks.layout.sidebar = shown;
    this._save({ sidebarHidden: !shown });
  }

  /** Each sidebar fieldset folds up when its legend is clicked. */
  _collapsible() {
    const collapsed = new Set(this.saved.collapsed || []);
    for (const fs of document.querySelectorAll("#sidebar fieldset")) {
      const legend = fs.querySelector(":scope > legend");
      if (!legend) continue;
      const name = legend.textContent.trim();
      legend.tabIndex = 0;
      legend.setAttribute("role", "button");
      legend.title = "fold or unfold this panel";
      const set = (folded) => {
        fs.classList.toggle("collapsed", folded);
        legend.setAttribute("aria-expanded", String(!folded));
      };
      set(collapsed.has(name));
      const toggle = () => {
        set(!fs.classList.contains("collapsed"));
        if (fs.classList.contains("collapsed")) collapsed.add(name);
        else collapsed.delete(name);
        this._save({ collapsed: [...collapsed] });
      };
      legend.addEventListener("click", toggle);
      legend.addEventListener("keydown", (ev) => {
        if (ev.key === "Enter" || ev.key === " ") {
          ev.preventDefault();
          toggle();
        }
      });
    }
  }

  _save(part) {
    this.saved = { ...this.saved, ...part };
    try {
      localStorage.setItem(STORE, JSON.stringify(this.saved));
    } catch {
      // private mode or full storage: the layout is simply not remembered
    }
  }
}
