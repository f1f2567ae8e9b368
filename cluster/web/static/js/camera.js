// Mouse navigation over a view document (docs/contract.md#view-document; world
// space, OpenGL eye space):
// drag = trackball rotation about `center`, shift-drag = pan, wheel = zoom,
// double-click = back to the first view. All functions return new documents.

import { clamp, clone, round } from "./util.js";

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.hypot(a[0], a[1], a[2]);
const unit = (a) => {
  const n = norm(a);
  return n > 0 ? scale(a, 1 / n) : a;
};

/** Rotate v about unit axis k by angle (Rodrigues). */
function rotate(v, k, angle) {
  const c = Math.cos(angle);
  const s = Math.sin(angle);
  return add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1 - c)));
}

/** Orthonormal camera basis {forward, right, up} of a view document. */
export function basis(view) {
  const forward = unit(sub(view.center, view.eye));
  let right = cross(forward, view.up);
  if (norm(right) < 1e-9) right = cross(forward, [1, 0, 0]);
  right = unit(right);
  const up = cross(right, forward);
  return { forward, right, up };
}

const r6 = (v) => v.map((x) => round(x, 6));

/** Trackball: a drag of (dx, dy) pixels on a canvas `size` pixels tall. */
export function orbit(view, dx, dy, size) {
  const { right, up } = basis(view);
  const speed = Math.PI / Math.max(1, size); // half a turn across the canvas
  // Rotating the scene right = moving the eye left around the centre.
  const axis = unit(add(scale(up, -dx), scale(right, -dy)));
  const angle = Math.hypot(dx, dy) * speed;
  if (!(angle > 0)) return clone(view);
  const offset = rotate(sub(view.eye, view.center), axis, angle);
  const newUp = rotate(up, axis, angle);
  return { ...clone(view), eye: r6(add(view.center, offset)), up: r6(unit(newUp)) };
}

/** The visible world height at the centre (for panning in world units). */
function visibleHeight(view) {
  if (view.projection === "perspective") {
    const dist = norm(sub(view.eye, view.center));
    return 2 * dist * Math.tan(((view.fov_y || 30) * Math.PI) / 360);
  }
  return view.ortho_height || 1.2;
}

/** Pan by (dx, dy) pixels: the scene follows the pointer. */
export function pan(view, dx, dy, sizePx) {
  const { right, up } = basis(view);
  const perPixel = visibleHeight(view) / Math.max(1, sizePx);
  const move = add(scale(right, -dx * perPixel), scale(up, dy * perPixel));
  return { ...clone(view), eye: r6(add(view.eye, move)), center: r6(add(view.center, move)) };
}

/** Zoom by a wheel delta (positive = out). */
export function zoom(view, deltaY) {
  const factor = Math.exp(clamp(deltaY, -500, 500) * 0.0015);
  const out = clone(view);
  if (view.projection === "perspective") {
    const offset = sub(view.eye, view.center);
    const dist = clamp(norm(offset) * factor, 0.6, 50);
    out.eye = r6(add(view.center, scale(unit(offset), dist)));
  } else {
    out.ortho_height = round(clamp((view.ortho_height || 1.2) * factor, 0.05, 20), 6);
  }
  return out;
}
