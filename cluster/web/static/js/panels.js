// The style panels: every field of the style document
// (docs/contract.md#style-document), per set.
//
// The panels edit a working copy of the style and call onEdit(style, final)
// after each change (final = false while a slider or point is being dragged).
// setStyle() replaces the working copy, e.g. with the host's accepted style
// or, after a rejection, with the last accepted one.

import { PointEditor, histogramPainter } from "./pointeditor.js";
import { SpherePicker } from "./sphere.js";
import { Tf2dPanel } from "./tf2d.js";
import { bandColours, celKeys, isCel, smoothKeys } from "./tone.js";
import { clamp, clone, hexToRgb, rgbToHex, round } from "./util.js";

export const MAX_SETS = 8;
const SET_COLOURS = [
  [0.95, 0.85, 0.7],
  [0.85, 0.35, 0.3],
  [0.35, 0.6, 0.9],
  [0.4, 0.8, 0.45],
  [0.9, 0.75, 0.3],
  [0.7, 0.45, 0.85],
  [0.3, 0.8, 0.8],
  [0.6, 0.6, 0.6],
];

const $ = (id) => document.getElementById(id);

const TYPED = new Set(["text", "number"]);

/** Style-document defaults for the parts of a new set (the transfer is made per volume). */
function defaultSet(name, transfer) {
  return {
    name,
    enabled: true,
    transfer,
    tone: { enabled: true, keys: [[-1, 0.25, 0.3, 0.6], [1, 1.0, 0.85, 0.5]], bands: 0, band_smooth: 0 },
    silhouette: { enabled: true, width: 0.2, fade: 0.2, opacity: 1.0, color: [0, 0, 0] },
    specular: { enabled: true, strength: 0.4, shininess: 24, color: [1, 1, 1] },
    gradient: { enabled: true, tone: [[0, 1], [1, 1]], outline: [[0, 0], [0.15, 1], [1, 1]] },
    position: {
      enabled: false,
      space: "view",
      axis: [0, 0, -1],
      points: [[0, 1, 1, 1, 0.2], [1, 1, 1, 1, 1]],
    },
  };
}

export class StylePanels {
  constructor({ onEdit }) {
    this.onEdit = onEdit;
    this.style = null;
    this.selected = 0;
    this.volume = {};
    this.logHist = true;
    this.settled = false; // another client's style is being shown (see _setValue)
    this._build();
  }

  get set() {
    return this.style.sets[this.selected];
  }

  setVolume(volume) {
    this.volume = volume || {};
    this._syncTfRange();
    if (this.style) this.tf2d.refresh();
  }

  /** Replace the working style; `force` also overwrites the control being
   * edited; `external` (another client's style, input settled) overwrites
   * focused controls other than text fields. */
  setStyle(style, force = false, external = false) {
    if (force && document.activeElement && document.activeElement !== document.body) {
      document.activeElement.blur();
    }
    this.style = clone(style);
    this.selected = clamp(this.selected, 0, this.style.sets.length - 1);
    this.settled = external;
    try {
      this._refresh();
    } finally {
      this.settled = false;
    }
  }

  /** Set a control's value unless the user is editing it right now (has focus):
   * a host reply must not overwrite half-typed input. While a state set by
   * another client is shown (`settled`), focused sliders, colours and menus
   * follow it too (input has settled; they merely kept the focus); text and
   * number fields that have focus are still left alone. */
  _setValue(el, value) {
    if (document.activeElement !== el || (this.settled && !TYPED.has(el.type))) el.value = value;
  }

  _emit(final) {
    this.onEdit(clone(this.style), final);
  }

  // ---------------------------------------------------------------- building
  _build() {
    // Scene-wide fields.
    this._colour("background", () => this.style.background, (v) => (this.style.background = v));
    this._range("sampling", () => this.style.sampling, (v) => (this.style.sampling = v));
    // corners | interpolated (docs/contract.md#classification); the host's style always has it.
    this._select("classification", () => this.style.classification, (v) => (this.style.classification = v));
    ["x", "y", "z"].forEach((axis, i) => {
      $(`light-${axis}`).addEventListener("change", (ev) => {
        const v = Number(ev.target.value);
        this.style.light[i] = Number.isFinite(v) ? v : 0;
        this._drawLightPad();
        this._emit(true);
      });
    });
    this._bindLightPad();
    this._check("depth-enabled", () => this.style.depth_cue.enabled, (v) => (this.style.depth_cue.enabled = v));
    this._colour("depth-near", () => this.style.depth_cue.near, (v) => (this.style.depth_cue.near = v));
    this._colour("depth-far", () => this.style.depth_cue.far, (v) => (this.style.depth_cue.far = v));
    // Depth halos (frame-wide; docs/style.md#depth-halos); the host's style always has them.
    const halo = () => (this.style.halo ??= { enabled: false, width: 6, strength: 0.6, color: [0, 0, 0] });
    this._check("halo-enabled", () => halo().enabled, (v) => (halo().enabled = v));
    this._range("halo-width", () => halo().width, (v) => (halo().width = v));
    this._range("halo-strength", () => halo().strength, (v) => (halo().strength = v));
    this._colour("halo-color", () => halo().color, (v) => (halo().color = v));

    // Sets.
    $("set-add").addEventListener("click", () => this.addSet());
    $("set-remove").addEventListener("click", () => this.removeSet(this.selected));
    $("set-up").addEventListener("click", () => this.moveSet(this.selected, -1));
    $("set-down").addEventListener("click", () => this.moveSet(this.selected, +1));
    $("set-name").addEventListener("change", (ev) => {
      const name = ev.target.value.trim();
      if (!name) return;
      this.set.name = name;
      this._renderSetList();
      this._emit(true);
    });

    // Transfer function.
    this.tf = new PointEditor($("tf"), {
      xRange: [0, 255],
      yAt: 4,
      colorAt: 1,
      onChange: (pts, final) => {
        this.set.transfer.points = pts;
        this._renderSetList();
        this._emit(final);
      },
      onSelect: () => this._syncPointColour(this.tf, "tf-color"),
      drawBackground: histogramPainter(() => this._histogram()),
    });
    $("tf-log").addEventListener("change", (ev) => {
      this.logHist = ev.target.checked;
      this.tf.draw();
    });
    $("tf-space").addEventListener("change", (ev) => this._convertSpace(ev.target.value));
    this._pointColour("tf-color", () => this.tf);
    // 2-D transfer function: its edits go out as a patch of the sets (tf2d.js).
    this.tf2d = new Tf2dPanel({
      set: () => this.set,
      volume: () => this.volume,
      onEdit: (final) => {
        this._renderSetList();
        this.onEdit(clone(this.style), final, { sets: clone(this.style.sets) });
      },
    });

    // Tone.
    this.tone = new PointEditor($("tone"), {
      xRange: [-1, 1],
      yAt: null,
      colorAt: 1,
      onChange: (pts, final) => {
        this.set.tone.keys = pts;
        $("tone-cel").checked = isCel(pts);
        this._emit(final);
      },
      onSelect: () => this._syncPointColour(this.tone, "tone-color"),
    });
    this._check("tone-enabled", () => this.set.tone.enabled, (v) => (this.set.tone.enabled = v));
    $("tone-cel").addEventListener("change", (ev) => {
      const colours = bandColours(this.set.tone.keys);
      this.set.tone.keys = ev.target.checked ? celKeys(colours) : smoothKeys(colours);
      this.tone.setPoints(this.set.tone.keys);
      this._emit(true);
    });
    this._pointColour("tone-color", () => this.tone);
    // Toon bands: 0 is off; 1 band would be no band, so the slider's 1 means off too.
    this._range("tone-bands", () => this.set.tone.bands ?? 0, (v) => (this.set.tone.bands = v >= 2 ? v : 0));
    this._range("tone-band_smooth", () => this.set.tone.band_smooth ?? 0, (v) => (this.set.tone.band_smooth = v));

    // Silhouette and specular.
    this._check("sil-enabled", () => this.set.silhouette.enabled, (v) => (this.set.silhouette.enabled = v));
    for (const f of ["width", "fade", "opacity"]) {
      this._range(`sil-${f}`, () => this.set.silhouette[f], (v) => (this.set.silhouette[f] = v));
    }
    this._colour("sil-color", () => this.set.silhouette.color, (v) => (this.set.silhouette.color = v));
    // Curvature contours: the slider's 0 is off (null in the document).
    this._range("sil-thickness", () => this.set.silhouette.thickness ?? 0, (v) => (this.set.silhouette.thickness = v > 0 ? v : null));
    this._check("spec-enabled", () => this.set.specular.enabled, (v) => (this.set.specular.enabled = v));
    this._range("spec-strength", () => this.set.specular.strength, (v) => (this.set.specular.strength = v));
    this._range("spec-shininess", () => this.set.specular.shininess, (v) => (this.set.specular.shininess = v));
    this._colour("spec-color", () => this.set.specular.color, (v) => (this.set.specular.color = v));
    // Lit sphere: a picker of its own (sphere.js); main.js gives it the connection.
    this.sphere = new SpherePicker(this);

    // Gradient-magnitude maps.
    this._check("grad-enabled", () => this.set.gradient.enabled, (v) => (this.set.gradient.enabled = v));
    const gEditor = (id, key) =>
      new PointEditor($(id), {
        xRange: [0, 1],
        yAt: 1,
        yMax: 2,
        onChange: (pts, final) => {
          this.set.gradient[key] = pts;
          this._emit(final);
        },
      });
    this.g1 = gEditor("g1", "tone");
    this.g2 = gEditor("g2", "outline");

    // Position modulation.
    this._check("pos-enabled", () => this.set.position.enabled, (v) => (this.set.position.enabled = v));
    $("pos-space").addEventListener("change", (ev) => {
      this.set.position.space = ev.target.value;
      this._emit(true);
    });
    ["ax", "ay", "az"].forEach((id, i) => {
      $(`pos-${id}`).addEventListener("change", (ev) => {
        const v = Number(ev.target.value);
        this.set.position.axis[i] = Number.isFinite(v) ? v : 0;
        this._emit(true);
      });
    });
    this.pos = new PointEditor($("pos"), {
      xRange: [0, 1],
      yAt: 4,
      colorAt: 1,
      onChange: (pts, final) => {
        this.set.position.points = pts;
        this._emit(final);
      },
      onSelect: () => this._syncPointColour(this.pos, "pos-color"),
    });
    this._pointColour("pos-color", () => this.pos);
  }

  // Generic control bindings: `input` events are drafts, `change` is final.
  _range(id, get, set) {
    const el = $(id);
    const out = $(`${id}-out`);
    this._ranges = this._ranges || [];
    this._ranges.push(() => {
      this._setValue(el, get());
      if (out) out.textContent = round(get(), 3);
    });
    const apply = (final) => {
      set(Number(el.value));
      if (out) out.textContent = round(Number(el.value), 3);
      this._emit(final);
    };
    el.addEventListener("input", () => apply(false));
    el.addEventListener("change", () => apply(true));
  }
  _colour(id, get, set) {
    const el = $(id);
    this._colours = this._colours || [];
    this._colours.push(() => this._setValue(el, rgbToHex(get())));
    el.addEventListener("input", () => {
      set(hexToRgb(el.value));
      this._emit(false);
    });
    el.addEventListener("change", () => {
      set(hexToRgb(el.value));
      this._emit(true);
    });
  }
  _check(id, get, set) {
    const el = $(id);
    this._checks = this._checks || [];
    this._checks.push(() => (el.checked = Boolean(get())));
    el.addEventListener("change", () => {
      set(el.checked);
      if (id === "pos-enabled" || id.startsWith("set-")) this._renderSetList();
      this._emit(true);
    });
  }
  _select(id, get, set) {
    const el = $(id);
    this._selects = this._selects || [];
    this._selects.push(() => this._setValue(el, get()));
    el.addEventListener("change", () => {
      set(el.value);
      this._emit(true);
    });
  }
  _pointColour(id, editor) {
    const el = $(id);
    el.addEventListener("input", () => editor().setSelectedColor(hexToRgb(el.value)));
  }
  _syncPointColour(editor, id) {
    const rgb = editor.selectedColor();
    if (rgb) $(id).value = rgbToHex(rgb);
  }

  // ---------------------------------------------------------------- light pad
  _bindLightPad() {
    const pad = $("light-pad");
    const setFrom = (ev) => {
      const r = pad.getBoundingClientRect();
      let x = ((ev.clientX - r.left) / r.width) * 2 - 1;
      let y = 1 - ((ev.clientY - r.top) / r.height) * 2;
      const n = Math.hypot(x, y);
      if (n > 1) {
        x /= n;
        y /= n;
      }
      const z = Math.sqrt(Math.max(0, 1 - x * x - y * y));
      this.style.light = [round(x, 3), round(y, 3), round(z, 3)];
      this._refreshLight();
    };
    let down = false;
    pad.addEventListener("pointerdown", (ev) => {
      down = true;
      pad.setPointerCapture(ev.pointerId);
      setFrom(ev);
      this._emit(false);
    });
    pad.addEventListener("pointermove", (ev) => {
      if (!down) return;
      setFrom(ev);
      this._emit(false);
    });
    pad.addEventListener("pointerup", () => {
      if (!down) return;
      down = false;
      this._emit(true);
    });
  }
  _refreshLight() {
    ["x", "y", "z"].forEach((a, i) => this._setValue($(`light-${a}`), round(this.style.light[i], 3)));
    this._drawLightPad();
  }
  _drawLightPad() {
    const pad = $("light-pad");
    const ctx = pad.getContext("2d");
    const { width: w, height: h } = pad;
    ctx.clearRect(0, 0, w, h);
    const l = this.style.light;
    const n = Math.hypot(...l) || 1;
    const [x, y, z] = l.map((v) => v / n);
    const g = ctx.createRadialGradient(w / 2 + (x * w) / 3, h / 2 - (y * h) / 3, 2, w / 2, h / 2, w / 2);
    g.addColorStop(0, z >= 0 ? "#fff6d0" : "#bbb");
    g.addColorStop(1, "#777");
    ctx.fillStyle = g;
    ctx.beginPath();
    ctx.arc(w / 2, h / 2, w / 2 - 1, 0, 2 * Math.PI);
    ctx.fill();
    ctx.fillStyle = z >= 0 ? "#e0a000" : "#444";
    ctx.beginPath();
    ctx.arc(w / 2 + (x * (w - 8)) / 2, h / 2 - (y * (h - 8)) / 2, 4, 0, 2 * Math.PI);
    ctx.fill();
  }

  // ---------------------------------------------------------------- sets
  addSet() {
    if (this.style.sets.length >= MAX_SETS) return false;
    const i = this.style.sets.length;
    const colour = SET_COLOURS[i % SET_COLOURS.length];
    const names = new Set(this.style.sets.map((s) => s.name));
    let n = i + 1;
    while (names.has(`set${n}`)) n++;
    this.style.sets.push(defaultSet(`set${n}`, this._newTransfer(colour)));
    this.selected = this.style.sets.length - 1;
    this._refresh();
    this._emit(true);
    return true;
  }
  removeSet(i) {
    if (this.style.sets.length <= 1) return false;
    this.style.sets.splice(i, 1);
    this.selected = clamp(this.selected, 0, this.style.sets.length - 1);
    this._refresh();
    this._emit(true);
    return true;
  }
  moveSet(i, delta) {
    const j = i + delta;
    if (j < 0 || j >= this.style.sets.length) return false;
    const sets = this.style.sets;
    [sets[i], sets[j]] = [sets[j], sets[i]];
    this.selected = j;
    this._refresh();
    this._emit(true);
    return true;
  }
  selectSet(i) {
    this.selected = clamp(i, 0, this.style.sets.length - 1);
    this._refresh();
  }

  /** A transfer for a new set: an opaque band over the upper part of the data. */
  _newTransfer(rgb) {
    const [lo, hi] = this.volume.value_range || [0, 255];
    const space = this.volume.value_range ? "value" : "index";
    const [a, b] = space === "value" ? [lo, hi] : [0, 255];
    const at = (f) => round(a + f * (b - a), 4);
    return {
      space,
      points: [
        [at(0), ...rgb, 0],
        [at(0.45), ...rgb, 0],
        [at(0.6), ...rgb, 0.5],
        [at(1), ...rgb, 0.8],
      ],
    };
  }

  _renderSetList() {
    const ul = $("set-list");
    ul.replaceChildren();
    this.style.sets.forEach((s, i) => {
      const li = document.createElement("li");
      li.dataset.testid = `set-item-${i}`;
      li.className = i === this.selected ? "selected" : "";
      const cb = document.createElement("input");
      cb.type = "checkbox";
      cb.checked = s.enabled !== false;
      cb.dataset.testid = `set-enabled-${i}`;
      cb.title = "enabled";
      cb.addEventListener("click", (ev) => ev.stopPropagation());
      cb.addEventListener("change", () => {
        s.enabled = cb.checked;
        this._emit(true);
      });
      const sw = document.createElement("span");
      sw.className = "swatch";
      const pts = (s.transfer && s.transfer.points) || [];
      const top = pts.reduce((m, p) => (p[4] > (m ? m[4] : -1) ? p : m), null);
      sw.style.background = top ? rgbToHex(top.slice(1, 4)) : "#fff";
      const label = document.createElement("span");
      label.textContent = s.name;
      li.append(cb, sw, label);
      li.addEventListener("click", () => this.selectSet(i));
      ul.append(li);
    });
    $("set-add").disabled = this.style.sets.length >= MAX_SETS;
    $("set-remove").disabled = this.style.sets.length <= 1;
  }

  // ---------------------------------------------------------------- transfer space
  _histogram() {
    const v = this.volume;
    const space = this.set ? this.set.transfer.space : "value";
    if (space === "index") {
      if (v.index_histogram) {
        const edges = v.index_histogram.map((_, i) => i - 0.5).concat([v.index_histogram.length - 0.5]);
        return { counts: v.index_histogram, edges, log: this.logHist };
      }
      if (v.histogram && v.histogram_edges && v.value_range) {
        // Without the quantiser's levels, index space is drawn as a linear
        // map of the value range (exact only for 8-bit input).
        const [lo, hi] = v.value_range;
        const s = hi > lo ? 255 / (hi - lo) : 1;
        return { counts: v.histogram, edges: v.histogram_edges.map((e) => (e - lo) * s), log: this.logHist };
      }
      return null;
    }
    if (!v.histogram || !v.histogram_edges) return null;
    return { counts: v.histogram, edges: v.histogram_edges, log: this.logHist };
  }

  _valueToIndex(x) {
    const levels = this.volume.levels;
    if (levels && levels.length) {
      let best = 0;
      levels.forEach((l, i) => {
        if (Math.abs(l - x) < Math.abs(levels[best] - x)) best = i;
      });
      return best;
    }
    const [lo, hi] = this.volume.value_range || [0, 255];
    return hi > lo ? clamp(((x - lo) / (hi - lo)) * 255, 0, 255) : 0;
  }
  _indexToValue(i) {
    const levels = this.volume.levels;
    if (levels && levels.length) return levels[clamp(Math.round(i), 0, levels.length - 1)];
    const [lo, hi] = this.volume.value_range || [0, 255];
    return lo + (i / 255) * (hi - lo);
  }
  _convertSpace(space) {
    const t = this.set.transfer;
    if (t.space === space) return;
    const conv = space === "index" ? (x) => this._valueToIndex(x) : (x) => this._indexToValue(x);
    t.points = t.points.map((p) => [round(conv(p[0]), 4), ...p.slice(1)]);
    this.tf2d.convert(conv);
    for (let i = 1; i < t.points.length; i++) t.points[i][0] = Math.max(t.points[i][0], t.points[i - 1][0]);
    t.space = space;
    this._refresh();
    this._emit(true);
  }
  _syncTfRange() {
    if (!this.style) return;
    const space = this.set.transfer.space || "index";
    if (space === "index") {
      this.tf.setRange(0, 255);
      return;
    }
    let [lo, hi] = this.volume.value_range || [0, 255];
    for (const p of this.set.transfer.points) {
      lo = Math.min(lo, p[0]);
      hi = Math.max(hi, p[0]);
    }
    this.tf.setRange(lo, hi);
  }

  // ---------------------------------------------------------------- refresh
  _refresh() {
    if (!this.style) return;
    const s = this.set;
    for (const f of [...this._ranges, ...this._colours, ...this._checks, ...this._selects]) f();
    this._refreshLight();
    this._renderSetList();
    this._setValue($("set-name"), s.name);
    $("tf-space").value = s.transfer.space || "index";
    this._syncTfRange();
    this.tf.setPoints(s.transfer.points);
    this._syncPointColour(this.tf, "tf-color");
    this.tf2d.refresh();
    this.sphere.refresh();
    this.tone.setPoints(s.tone.keys);
    $("tone-cel").checked = isCel(s.tone.keys);
    this._syncPointColour(this.tone, "tone-color");
    const gMax = (pts) => (Math.max(...pts.map((p) => p[1])) > 2 ? 4 : 2);
    this.g1.yMax = gMax(s.gradient.tone);
    this.g2.yMax = gMax(s.gradient.outline);
    this.g1.setPoints(s.gradient.tone);
    this.g2.setPoints(s.gradient.outline);
    $("pos-space").value = s.position.space;
    ["ax", "ay", "az"].forEach((id, i) => this._setValue($(`pos-${id}`), round(s.position.axis[i], 3)));
    this.pos.setPoints(s.position.points);
    this._syncPointColour(this.pos, "pos-color");
  }
}
