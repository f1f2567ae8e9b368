// Tone keys: the smooth look spreads key colours over N.L in [-1, 1]; the
// abrupt (cel) look puts pairs of keys close together at band boundaries.

import { round } from "./util.js";

/** Gap between the two keys of a cel boundary (in N.L units). */
export const CEL_GAP = 0.04;

const sameColour = (a, b) => Math.max(...[1, 2, 3].map((c) => Math.abs(a[c] - b[c]))) < 1e-3;

/** True when some neighbouring keys with different colours are closer than 0.1. */
export function isCel(keys) {
  for (let i = 1; i < keys.length; i++) {
    if (keys[i][0] - keys[i - 1][0] < 0.1 && !sameColour(keys[i], keys[i - 1])) return true;
  }
  return false;
}

/** The distinct colours of a key list, in order (runs of one colour collapse). */
export function bandColours(keys) {
  const out = [];
  for (const k of keys) {
    if (!out.length || !sameColour(out[out.length - 1], k)) out.push(k);
  }
  return out.map((k) => k.slice(1, 4));
}

/** Cel keys: n flat bands of equal width, abrupt steps between them. */
export function celKeys(colours) {
  if (colours.length < 2) return [[-1, ...colours[0]], [1, ...colours[0]]];
  const n = colours.length;
  const keys = [[-1, ...colours[0]]];
  for (let i = 1; i < n; i++) {
    const b = -1 + (2 * i) / n;
    keys.push([round(b - CEL_GAP / 2), ...colours[i - 1]]);
    keys.push([round(b + CEL_GAP / 2), ...colours[i]]);
  }
  keys.push([1, ...colours[n - 1]]);
  return keys;
}

/** Smooth keys: colours spread evenly over [-1, 1]. */
export function smoothKeys(colours) {
  if (colours.length < 2) return [[-1, ...colours[0]], [1, ...colours[0]]];
  const n = colours.length;
  return colours.map((c, i) => [round(-1 + (2 * i) / (n - 1)), ...c]);
}
