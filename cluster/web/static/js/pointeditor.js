// A control-point editor drawn on a canvas, used for every curve of a set:
// the transfer function (x = value, height = opacity, colour per point), the
// tone keys (a colour strip: x only), the two gradient-magnitude maps
// (x = magnitude, height = factor) and the position ramp (x = u, height =
// opacity, colour per point).
//
// Points are plain arrays, e.g. [x, r, g, b, a]: `x` is component 0, `yAt`
// names the component drawn as height (or null), `colorAt` the first of three
// colour components (or null). Drag moves a point, double-click on empty
// space adds one, right-click removes one (never below `minPoints`).

import { canvasPx, clamp, clone, lerpPoints, rgbToHex, round } from "./util.js";

const HIT = 8; // pixels

export class PointEditor {
  constructor(canvas, opts) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.xRange = opts.xRange || [0, 1];
    this.yAt = opts.yAt ?? null;
    this.yMax = opts.yMax ?? 1;
    this.colorAt = opts.colorAt ?? null;
    this.minPoints = opts.minPoints ?? 1;
    this.onChange = opts.onChange || (() => {});
    this.onSelect = opts.onSelect || (() => {});
    this.drawBackground = opts.drawBackground || null;
    this.points = [];
    this.selected = 0;
    this.dragging = null;
    this._bind();
  }

  setPoints(points) {
    // Mid-drag, the local points are the newest; replacing them would also
    // orphan the point being dragged.
    if (this.dragging) return;
    this.points = clone(points || []);
    this.points.sort((a, b) => a[0] - b[0]);
    this.selected = clamp(this.selected, 0, Math.max(0, this.points.length - 1));
    this.draw();
  }

  setRange(lo, hi) {
    this.xRange = hi > lo ? [lo, hi] : [lo, lo + 1];
    this.draw();
  }

  selectedColor() {
    const p = this.points[this.selected];
    return p && this.colorAt !== null ? p.slice(this.colorAt, this.colorAt + 3) : null;
  }

  setSelectedColor(rgb) {
    const p = this.points[this.selected];
    if (!p || this.colorAt === null) return;
    for (let c = 0; c < 3; c++) p[this.colorAt + c] = rgb[c];
    this.draw();
    this.onChange(clone(this.points), true);
  }

  // --- geometry -----------------------------------------------------------
  _pad() {
    return this.yAt === null ? { l: 6, r: 6, t: 4, b: 4 } : { l: 6, r: 6, t: 6, b: 6 };
  }
  _toPx(p) {
    const { width: w, height: h } = this.canvas;
    const pad = this._pad();
    const [lo, hi] = this.xRange;
    const x = pad.l + ((p[0] - lo) / (hi - lo)) * (w - pad.l - pad.r);
    const y = this.yAt === null ? h / 2 : pad.t + (1 - p[this.yAt] / this.yMax) * (h - pad.t - pad.b);
    return [x, y];
  }
  _fromPx(x, y) {
    const { width: w, height: h } = this.canvas;
    const pad = this._pad();
    const [lo, hi] = this.xRange;
    const vx = lo + clamp((x - pad.l) / (w - pad.l - pad.r), 0, 1) * (hi - lo);
    const vy = clamp(1 - (y - pad.t) / (h - pad.t - pad.b), 0, 1) * this.yMax;
    return [vx, vy];
  }
  _hit(px, py) {
    let best = -1;
    let bestD = HIT;
    this.points.forEach((p, i) => {
      const [x, y] = this._toPx(p);
      const d = this.yAt === null ? Math.abs(x - px) : Math.hypot(x - px, y - py);
      if (d <= bestD) {
        best = i;
        bestD = d;
      }
    });
    return best;
  }
  _xDigits() {
    const span = this.xRange[1] - this.xRange[0];
    return span > 100 ? 2 : 4;
  }

  // --- interaction --------------------------------------------------------
  _bind() {
    const c = this.canvas;
    c.addEventListener("pointerdown", (ev) => {
      if (ev.button !== 0) return;
      const [px, py] = canvasPx(c, ev);
      const i = this._hit(px, py);
      if (i < 0) return;
      this.selected = i;
      this.dragging = this.points[i];
      c.setPointerCapture(ev.pointerId);
      this.onSelect(i);
      this.draw();
    });
    c.addEventListener("pointermove", (ev) => {
      if (!this.dragging) return;
      const [px, py] = canvasPx(c, ev);
      const [vx, vy] = this._fromPx(px, py);
      this.dragging[0] = round(vx, this._xDigits());
      if (this.yAt !== null) this.dragging[this.yAt] = round(vy, 4);
      this._resort();
      this.draw();
      this.onChange(clone(this.points), false);
    });
    const end = (ev) => {
      if (!this.dragging) return;
      this.dragging = null;
      if (c.hasPointerCapture(ev.pointerId)) c.releasePointerCapture(ev.pointerId);
      this.onChange(clone(this.points), true);
    };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
    c.addEventListener("dblclick", (ev) => {
      const [px, py] = canvasPx(c, ev);
      if (this._hit(px, py) >= 0) return;
      this.addAt(...this._fromPx(px, py));
    });
    c.addEventListener("contextmenu", (ev) => {
      ev.preventDefault();
      const [px, py] = canvasPx(c, ev);
      const i = this._hit(px, py);
      if (i >= 0) this.removeAt(i);
    });
  }

  _resort() {
    const keep = this.points[this.selected];
    this.points.sort((a, b) => a[0] - b[0]);
    this.selected = Math.max(0, this.points.indexOf(keep));
  }

  /** Add a point at data coordinates (x, y); colour interpolated. */
  addAt(vx, vy) {
    const width = this.points.length ? this.points[0].length : this.yAt === null ? 4 : 2;
    const p = new Array(width).fill(0);
    p[0] = round(vx, this._xDigits());
    if (this.colorAt !== null) {
      const rgb = lerpPoints(this.points, vx, this.colorAt, 3);
      for (let c = 0; c < 3; c++) p[this.colorAt + c] = round(rgb[c], 4);
    }
    if (this.yAt !== null) p[this.yAt] = round(vy, 4);
    this.points.push(p);
    this.selected = this.points.length - 1;
    this._resort();
    this.draw();
    this.onSelect(this.selected);
    this.onChange(clone(this.points), true);
  }

  removeAt(i) {
    if (this.points.length <= this.minPoints) return false;
    this.points.splice(i, 1);
    this.selected = clamp(this.selected, 0, this.points.length - 1);
    this.draw();
    this.onSelect(this.selected);
    this.onChange(clone(this.points), true);
    return true;
  }

  // --- drawing ------------------------------------------------------------
  draw() {
    const { ctx } = this;
    const { width: w, height: h } = this.canvas;
    ctx.clearRect(0, 0, w, h);
    if (this.drawBackground) this.drawBackground(ctx, w, h, this.xRange);
    if (!this.points.length) return;
    const pts = this.points.map((p) => this._toPx(p));
    if (this.yAt === null) {
      // Colour strip: the piecewise-linear colour across the whole range.
      for (let x = 0; x < w; x++) {
        const v = this._fromPx(x, 0)[0];
        const rgb = lerpPoints(this.points, v, this.colorAt ?? 1, 3);
        ctx.fillStyle = rgbToHex(rgb);
        ctx.fillRect(x, 8, 1, h - 16);
      }
    } else {
      const pad = this._pad();
      const grad = ctx.createLinearGradient(pad.l, 0, w - pad.r, 0);
      if (this.colorAt !== null) {
        this.points.forEach((p, i) => {
          const t = clamp((pts[i][0] - pad.l) / (w - pad.l - pad.r), 0, 1);
          grad.addColorStop(t, rgbToHex(p.slice(this.colorAt, this.colorAt + 3)));
        });
      } else {
        grad.addColorStop(0, "#9bb7e8");
        grad.addColorStop(1, "#9bb7e8");
      }
      ctx.beginPath();
      ctx.moveTo(pad.l, h - pad.b);
      ctx.lineTo(pad.l, pts[0][1]);
      pts.forEach(([x, y]) => ctx.lineTo(x, y));
      ctx.lineTo(w - pad.r, pts[pts.length - 1][1]);
      ctx.lineTo(w - pad.r, h - pad.b);
      ctx.closePath();
      ctx.globalAlpha = 0.55;
      ctx.fillStyle = grad;
      ctx.fill();
      ctx.globalAlpha = 1;
      ctx.strokeStyle = "#333";
      ctx.lineWidth = 1.2;
      ctx.beginPath();
      pts.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      ctx.stroke();
    }
    pts.forEach(([x, y], i) => {
      const p = this.points[i];
      ctx.beginPath();
      ctx.arc(x, y, i === this.selected ? 6 : 4.5, 0, 2 * Math.PI);
      ctx.fillStyle = this.colorAt !== null ? rgbToHex(p.slice(this.colorAt, this.colorAt + 3)) : "#fff";
      ctx.fill();
      ctx.lineWidth = i === this.selected ? 2.5 : 1.5;
      ctx.strokeStyle = i === this.selected ? "#2a6fdb" : "#222";
      ctx.stroke();
    });
  }
}

/** Background painter: the volume's histogram (optionally log-scaled). */
export function histogramPainter(getHist) {
  return (ctx, w, h, xRange) => {
    const hist = getHist();
    if (!hist || !hist.counts || !hist.counts.length) return;
    const { counts, edges, log } = hist;
    const f = (c) => (log ? Math.log1p(c) : c);
    const peak = Math.max(...counts.map(f)) || 1;
    ctx.fillStyle = "#d6d6d6";
    const [lo, hi] = xRange;
    for (let i = 0; i < counts.length; i++) {
      const x0 = ((edges[i] - lo) / (hi - lo)) * w;
      const x1 = ((edges[i + 1] - lo) / (hi - lo)) * w;
      const bh = (f(counts[i]) / peak) * (h - 4);
      ctx.fillRect(x0, h - bh, Math.max(1, x1 - x0), bh);
    }
  };
}
