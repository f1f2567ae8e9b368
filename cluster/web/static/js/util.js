// Small helpers shared by the page's modules: colours, numbers, hashing.

export const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

export const clone = (obj) => JSON.parse(JSON.stringify(obj));

/** [r, g, b] in [0, 1] -> "#rrggbb". */
export function rgbToHex(rgb) {
  const h = (c) => Math.round(clamp(Number(c) || 0, 0, 1) * 255).toString(16).padStart(2, "0");
  return `#${h(rgb[0])}${h(rgb[1])}${h(rgb[2])}`;
}

/** "#rrggbb" -> [r, g, b] in [0, 1], rounded to 4 decimals. */
export function hexToRgb(hex) {
  const n = parseInt(hex.slice(1), 16);
  const r4 = (v) => Math.round((v / 255) * 10000) / 10000;
  return [r4((n >> 16) & 255), r4((n >> 8) & 255), r4(n & 255)];
}

export const round = (v, digits = 4) => {
  const f = 10 ** digits;
  return Math.round(v * f) / f;
};

/** FNV-1a over bytes, as 8 hex digits: a cheap identity for test hooks. */
export function fnv1a(bytes) {
  let h = 0x811c9dc5;
  for (let i = 0; i < bytes.length; i++) {
    h ^= bytes[i];
    h = Math.imul(h, 0x01000193);
  }
  return (h >>> 0).toString(16).padStart(8, "0");
}

/** The q-th percentile (q in [0, 100]) of a numeric array, linear between
 * order statistics (the gateway's rule, cluster/summary.py); null for none. */
export function percentile(values, q) {
  if (!values.length) return null;
  const s = [...values].sort((a, b) => a - b);
  const pos = ((s.length - 1) * q) / 100;
  const lo = Math.floor(pos);
  const hi = Math.min(lo + 1, s.length - 1);
  return s[lo] + (s[hi] - s[lo]) * (pos - lo);
}

/** Piecewise-linear colour of sorted points at x (components from `at`). */
export function lerpPoints(points, x, at, count) {
  if (!points.length) return new Array(count).fill(0);
  if (x <= points[0][0]) return points[0].slice(at, at + count);
  const last = points[points.length - 1];
  if (x >= last[0]) return last.slice(at, at + count);
  for (let i = 1; i < points.length; i++) {
    const a = points[i - 1];
    const b = points[i];
    if (x <= b[0]) {
      const t = b[0] > a[0] ? (x - a[0]) / (b[0] - a[0]) : 0;
      const out = [];
      for (let c = 0; c < count; c++) out.push(a[at + c] + t * (b[at + c] - a[at + c]));
      return out;
    }
  }
  return last.slice(at, at + count);
}

/** Where a pointer event falls in a canvas's own pixels (the canvas may be shown scaled). */
export function canvasPx(canvas, ev) {
  const r = canvas.getBoundingClientRect();
  return [((ev.clientX - r.left) / r.width) * canvas.width, ((ev.clientY - r.top) / r.height) * canvas.height];
}
