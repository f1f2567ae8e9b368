// The 2-D transfer function of a set (docs/style.md: `transfer.primitives`):
// rectangles and triangles over (value, normalised gradient magnitude), drawn
// over the volume's log 2-D histogram (the hello's `volume.histogram2d`,
// docs/protocol.md#hello). x is the transfer's value axis (data units in
// "value" space, over [levels[0], levels[255]]; 0..255 in "index" space), y the
// gradient magnitude in [0, 1], 0 at the bottom.
//
// Drag a primitive to move it, a corner (rectangle) or vertex (triangle) of
// the selected one to reshape it; the buttons add and remove primitives; the
// colour and opacity controls edit the selected one. Removing the last one,
// or unticking "2-D", returns the set to its 1-D transfer (`points`).

import { canvasPx, clamp, clone, hexToRgb, rgbToHex, round } from "./util.js";

const $ = (id) => document.getElementById(id);
const HIT = 8; // pixels
const PAD = 6; // pixels around the plot
export const MAX_PRIMITIVES = 16;
const MIN_SPAN = 0.01; // of each axis: a primitive never collapses to zero area

/** The hello's histogram2d -> {rows, vbins, gbins} (rows[g * vbins + v], row 0 lowest). */
export function decodeHistogram(info) {
  if (!info || typeof info.log !== "string") return null;
  const bytes = atob(info.log);
  const rows = new Uint8Array(bytes.length);
  for (let i = 0; i < bytes.length; i++) rows[i] = bytes.charCodeAt(i);
  if (rows.length !== info.value_bins * info.gradient_bins) return null;
  return { rows, vbins: info.value_bins, gbins: info.gradient_bins };
}

export class Tf2dEditor {
  /** onChange(primitives, final); onSelect(index). */
  constructor(canvas, { onChange, onSelect }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.onChange = onChange;
    this.onSelect = onSelect || (() => {});
    this.prims = [];
    this.selected = 0;
    this.xRange = [0, 255];
    this.edges = null; // x of each histogram column's edges (vbins + 1)
    this.hist = null;
    this.drag = null;
    this._bind();
  }

  setPrimitives(prims) {
    if (this.drag) return; // mid-drag the local shapes are the newest
    this.prims = clone(prims || []);
    this.selected = clamp(this.selected, 0, Math.max(0, this.prims.length - 1));
    this.draw();
  }

  /** The value axis and the histogram drawn under it (`edges`: x of column edges). */
  setAxis(xRange, hist, edges) {
    this.xRange = xRange[1] > xRange[0] ? xRange : [xRange[0], xRange[0] + 1];
    this.hist = hist;
    this.edges = edges;
    this.draw();
  }

  // --- geometry -----------------------------------------------------------
  _toPx(v, g) {
    const { width: w, height: h } = this.canvas;
    const [lo, hi] = this.xRange;
    return [PAD + ((v - lo) / (hi - lo)) * (w - 2 * PAD), PAD + (1 - g) * (h - 2 * PAD)];
  }
  _fromPx(x, y) {
    const { width: w, height: h } = this.canvas;
    const [lo, hi] = this.xRange;
    const v = lo + clamp((x - PAD) / (w - 2 * PAD), 0, 1) * (hi - lo);
    return [v, clamp(1 - (y - PAD) / (h - 2 * PAD), 0, 1)];
  }
  _digits() {
    return this.xRange[1] - this.xRange[0] > 100 ? 2 : 4;
  }
  /** A value rounded for the document, and still inside the axis (the host checks it). */
  _x(v) {
    return clamp(round(v, this._digits()), this.xRange[0], this.xRange[1]);
  }
  static _g(g) {
    return clamp(round(g, 4), 0, 1);
  }
  /** The corners (rectangle) or vertices (triangle) as [v, g] points. */
  static corners(p) {
    if (p.shape === "triangle") return p.vertices.map((q) => [q[0], q[1]]);
    const [v0, v1] = p.value;
    const [g0, g1] = p.gradient;
    return [[v0, g0], [v1, g0], [v1, g1], [v0, g1]];
  }
  _inside(p, v, g) {
    if (p.shape === "rectangle") {
      return v >= p.value[0] && v <= p.value[1] && g >= p.gradient[0] && g <= p.gradient[1];
    }
    const [a, b, c] = p.vertices;
    const s = (p1, p2) => (p2[0] - p1[0]) * (g - p1[1]) - (p2[1] - p1[1]) * (v - p1[0]);
    const d = [s(a, b), s(b, c), s(c, a)];
    return d.every((x) => x >= 0) || d.every((x) => x <= 0);
  }
  _hitHandle(px, py) {
    const order = [this.selected, ...this.prims.keys()].filter((i, k, all) => i < this.prims.length && all.indexOf(i) === k);
    for (const i of order) {
      const pts = Tf2dEditor.corners(this.prims[i]);
      for (let k = 0; k < pts.length; k++) {
        const [x, y] = this._toPx(...pts[k]);
        if (Math.hypot(x - px, y - py) <= HIT) return { index: i, corner: k };
      }
    }
    return null;
  }
  _hitBody(px, py) {
    const [v, g] = this._fromPx(px, py);
    for (let i = this.prims.length - 1; i >= 0; i--) if (this._inside(this.prims[i], v, g)) return i;
    return -1;
  }

  // --- editing ------------------------------------------------------------
  _reshape(p, corner, v, g, start) {
    const [lo, hi] = this.xRange;
    const dv = MIN_SPAN * (hi - lo);
    if (p.shape === "rectangle") {
      // The opposite corner stays where it was when the drag began.
      const fixed = Tf2dEditor.corners(start)[(corner + 2) % 4];
      let [v0, v1] = [Math.min(fixed[0], v), Math.max(fixed[0], v)];
      let [g0, g1] = [Math.min(fixed[1], g), Math.max(fixed[1], g)];
      if (v1 - v0 < dv) [v0, v1] = v < fixed[0] ? [fixed[0] - dv, fixed[0]] : [fixed[0], fixed[0] + dv];
      if (g1 - g0 < MIN_SPAN) [g0, g1] = g < fixed[1] ? [fixed[1] - MIN_SPAN, fixed[1]] : [fixed[1], fixed[1] + MIN_SPAN];
      p.value = [this._x(v0), this._x(v1)];
      p.gradient = [Tf2dEditor._g(g0), Tf2dEditor._g(g1)];
      return;
    }
    const verts = p.vertices.map((q) => [q[0], q[1]]);
    verts[corner] = [this._x(v), Tf2dEditor._g(g)];
    const [a, b, c] = verts;
    const area = Math.abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) / 2;
    if (area > 0.5 * MIN_SPAN * MIN_SPAN * (hi - lo)) p.vertices = verts; // else keep the last good one
  }
  _move(p, start, dv, dg) {
    const [lo, hi] = this.xRange;
    const pts = Tf2dEditor.corners(start);
    const vs = pts.map((q) => q[0]);
    const gs = pts.map((q) => q[1]);
    dv = clamp(dv, lo - Math.min(...vs), hi - Math.max(...vs));
    dg = clamp(dg, -Math.min(...gs), 1 - Math.max(...gs));
    if (p.shape === "rectangle") {
      p.value = start.value.map((x) => this._x(x + dv));
      p.gradient = start.gradient.map((x) => Tf2dEditor._g(x + dg));
    } else {
      p.vertices = start.vertices.map((q) => [this._x(q[0] + dv), Tf2dEditor._g(q[1] + dg)]);
    }
  }

  _bind() {
    const c = this.canvas;
    c.addEventListener("pointerdown", (ev) => {
      if (ev.button !== 0) return;
      const [px, py] = canvasPx(c, ev);
      const handle = this._hitHandle(px, py);
      const body = handle ? handle.index : this._hitBody(px, py);
      if (body < 0) return;
      this.selected = body;
      this.drag = { index: body, corner: handle ? handle.corner : null, at: this._fromPx(px, py), start: clone(this.prims[body]) };
      c.setPointerCapture(ev.pointerId);
      this.onSelect(body);
      this.draw();
    });
    c.addEventListener("pointermove", (ev) => {
      if (!this.drag) return;
      const [v, g] = this._fromPx(...canvasPx(c, ev));
      const p = this.prims[this.drag.index];
      if (this.drag.corner === null) this._move(p, this.drag.start, v - this.drag.at[0], g - this.drag.at[1]);
      else this._reshape(p, this.drag.corner, v, g, this.drag.start);
      this.draw();
      this.onChange(clone(this.prims), false);
    });
    const end = (ev) => {
      if (!this.drag) return;
      this.drag = null;
      if (c.hasPointerCapture(ev.pointerId)) c.releasePointerCapture(ev.pointerId);
      this.onChange(clone(this.prims), true);
    };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
  }

  // --- drawing ------------------------------------------------------------
  draw() {
    const { ctx } = this;
    const { width: w, height: h } = this.canvas;
    ctx.fillStyle = "#fafafa";
    ctx.fillRect(0, 0, w, h);
    this._drawHistogram();
    this.prims.forEach((p, i) => {
      const pts = Tf2dEditor.corners(p).map((q) => this._toPx(...q));
      ctx.beginPath();
      pts.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      ctx.closePath();
      ctx.globalAlpha = 0.25 + 0.5 * clamp(p.opacity ?? 1, 0, 1);
      ctx.fillStyle = rgbToHex(p.color || [1, 1, 1]);
      ctx.fill();
      ctx.globalAlpha = 1;
      ctx.lineWidth = i === this.selected ? 2.5 : 1.2;
      ctx.strokeStyle = i === this.selected ? "#2a6fdb" : "#222";
      ctx.stroke();
      if (i !== this.selected) return;
      for (const [x, y] of pts) {
        ctx.beginPath();
        ctx.arc(x, y, 4.5, 0, 2 * Math.PI);
        ctx.fillStyle = "#fff";
        ctx.fill();
        ctx.stroke();
      }
    });
  }
  _drawHistogram() {
    const { hist, edges, ctx } = this;
    if (!hist || !edges) return;
    const { rows, vbins, gbins } = hist;
    const { height: h } = this.canvas;
    const rowH = (h - 2 * PAD) / gbins;
    for (let gi = 0; gi < gbins; gi++) {
      const y = PAD + (gbins - 1 - gi) * rowH;
      for (let vi = 0; vi < vbins; vi++) {
        const level = rows[gi * vbins + vi];
        if (!level) continue;
        const x0 = this._toPx(edges[vi], 0)[0];
        const x1 = this._toPx(edges[vi + 1], 0)[0];
        const grey = Math.round(225 - (level / 255) * 190); // every occupied cell shows
        ctx.fillStyle = `rgb(${grey},${grey},${grey})`;
        ctx.fillRect(x0, y, Math.max(1, x1 - x0), Math.ceil(rowH));
      }
    }
  }
}

/** The panel: the 2-D switch, add/remove buttons, colour and opacity of the selected primitive. */
export class Tf2dPanel {
  /** set(): the panels' selected set; volume(): the hello's volume map; onEdit(final). */
  constructor({ set, volume, onEdit }) {
    this.set = set;
    this.volume = volume;
    this.onEdit = onEdit;
    this.editor = new Tf2dEditor($("tf2d"), {
      onChange: (prims, final) => {
        this.set().transfer.primitives = prims;
        this.onEdit(final);
      },
      onSelect: () => this._syncSelected(),
    });
    $("tf2d-enabled").addEventListener("change", (ev) => (ev.target.checked ? this._add("rectangle") : this._clear()));
    $("tf2d-add-rect").addEventListener("click", () => this._add("rectangle"));
    $("tf2d-add-tri").addEventListener("click", () => this._add("triangle"));
    $("tf2d-remove").addEventListener("click", () => this._remove());
    const paint = (final) => {
      const p = this._selectedPrim();
      if (!p) return;
      p.color = hexToRgb($("tf2d-color").value);
      p.opacity = round(Number($("tf2d-opacity").value), 3);
      $("tf2d-opacity-out").textContent = p.opacity;
      this.editor.setPrimitives(this.set().transfer.primitives);
      this.onEdit(final);
    };
    for (const id of ["tf2d-color", "tf2d-opacity"]) {
      $(id).addEventListener("input", () => paint(false));
      $(id).addEventListener("change", () => paint(true));
    }
  }

  _prims() {
    return this.set().transfer.primitives || [];
  }
  _selectedPrim() {
    return this._prims()[this.editor.selected] || null;
  }

  /** The value axis of the set's space and the x of each histogram column's edges. */
  _axis() {
    const v = this.volume();
    const space = this.set().transfer.space || "index";
    const levels = v.levels;
    if (space === "index" || !levels || levels.length !== 256) {
      const edges = Array.from({ length: 257 }, (_, i) => clamp(i - 0.5, 0, 255));
      if (space === "index") return { range: [0, 255], edges };
      const [lo, hi] = v.value_range || [0, 255];
      return { range: [lo, hi], edges: edges.map((e) => lo + (e / 255) * (hi - lo)) };
    }
    const edges = [levels[0]];
    for (let i = 1; i < 256; i++) edges.push((levels[i - 1] + levels[i]) / 2);
    edges.push(levels[255]);
    return { range: [levels[0], levels[255]], edges };
  }
  _at(f) {
    const [lo, hi] = this._axis().range;
    return round(lo + f * (hi - lo), hi - lo > 100 ? 2 : 4);
  }
  _colour() {
    const pts = this.set().transfer.points || [];
    const top = pts.reduce((m, p) => (p[4] > (m ? m[4] : -1) ? p : m), null);
    return top ? top.slice(1, 4) : [1, 0.6, 0.3];
  }
  _add(shape) {
    const prims = this._prims();
    if (prims.length >= MAX_PRIMITIVES) return;
    const color = this._colour();
    const p =
      shape === "rectangle"
        ? { shape, value: [this._at(0.4), this._at(0.9)], gradient: [0.3, 0.9], color, opacity: 0.6 }
        : { shape, vertices: [[this._at(0.2), 0], [this._at(0.6), 0], [this._at(0.4), 0.6]], color, opacity: 0.5 };
    this.set().transfer.primitives = [...prims, p];
    this.editor.selected = prims.length;
    this.refresh();
    this.onEdit(true);
  }
  _remove() {
    const prims = this._prims();
    if (!prims.length) return;
    prims.splice(this.editor.selected, 1);
    if (!prims.length) return this._clear();
    this.editor.selected = clamp(this.editor.selected, 0, prims.length - 1);
    this.refresh();
    this.onEdit(true);
  }
  _clear() {
    delete this.set().transfer.primitives; // the 1-D transfer (points) again
    this.refresh();
    this.onEdit(true);
  }

  /** Convert the primitives' value coordinates (a change of the transfer's space). */
  convert(conv) {
    const t = this.set().transfer;
    if (!t.primitives) return;
    const d = (xs) => xs.map((x) => conv(x)); // a level or an index: inside the new axis
    for (const p of t.primitives) {
      if (p.shape === "rectangle") p.value = d(p.value).sort((a, b) => a - b);
      else p.vertices = p.vertices.map((q) => [d([q[0]])[0], q[1]]);
    }
  }

  _syncSelected() {
    const p = this._selectedPrim();
    const on = Boolean(p);
    for (const id of ["tf2d-color", "tf2d-opacity", "tf2d-remove"]) $(id).disabled = !on;
    if (!p) return;
    if (document.activeElement !== $("tf2d-color")) $("tf2d-color").value = rgbToHex(p.color || [1, 1, 1]);
    if (document.activeElement !== $("tf2d-opacity")) $("tf2d-opacity").value = p.opacity ?? 1;
    $("tf2d-opacity-out").textContent = round(p.opacity ?? 1, 3);
  }

  refresh() {
    const prims = this._prims();
    const on = prims.length > 0;
    $("tf2d-enabled").checked = on;
    $("tf2d-panel").hidden = !on;
    $("tf").hidden = on; // the 1-D editor is not used while the set is 2-D
    $("tf2d-add-rect").disabled = $("tf2d-add-tri").disabled = prims.length >= MAX_PRIMITIVES;
    const { range, edges } = this._axis();
    this.editor.setAxis(range, decodeHistogram(this.volume().histogram2d), edges);
    this.editor.setPrimitives(prims);
    this._syncSelected();
  }
}
