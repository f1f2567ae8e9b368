// The clip panel: three axis-aligned slabs (x, y, z), each with a min and a
// max handle, and a plane through the view centre facing the eye.
//
// docs/contract.md#view-document: the view's `clip` is a list of up to 6
// world-space planes [nx, ny, nz, d] keeping samples with
// nx*x + ny*y + nz*z <= d. A slab's min handle is the plane [-1, 0, 0, -min]
// (keeps x >= min), its max handle [1, 0, 0, max] (keeps x <= max); a handle
// at the volume's face clips nothing and sends no plane, so the untouched
// panel sends []. The view plane
// keeps what lies behind the view centre c as seen from the eye: with f the
// unit direction eye -> centre, f.(p - c) >= 0, i.e. the plane [-f, -f.c].

import { basis } from "./camera.js";
import { round } from "./util.js";

export const MAX_PLANES = 6;
const AXES = ["x", "y", "z"];
const $ = (id) => document.getElementById(id);
const r6 = (v) => round(v, 6);

export class ClipPanel {
  /** onEdit(planes, final): final = false while a handle is being dragged. */
  constructor({ onEdit, onError }) {
    this.onEdit = onEdit;
    this.onError = onError;
    this.half = [0.5, 0.5, 0.5]; // half the volume box per axis (world units)
    this.viewPlane = null;
    for (const axis of AXES) {
      for (const end of ["min", "max"]) {
        const el = $(`clip-${axis}-${end}`);
        el.addEventListener("input", () => this.edited(axis, end, false));
        el.addEventListener("change", () => this.edited(axis, end, true));
      }
    }
    $("clip-view").addEventListener("click", () => this.clipAtView());
    $("clip-reset").addEventListener("click", () => this.reset());
    this.view = null;
  }

  /** The volume's box (hello.volume.world_size_xyz): the handles' ranges. */
  setVolume(volume) {
    const size = volume?.world_size_xyz || [1, 1, 1];
    this.half = size.map((s) => Number(s) / 2);
    AXES.forEach((axis, i) => {
      const h = this.half[i];
      for (const end of ["min", "max"]) {
        const el = $(`clip-${axis}-${end}`);
        el.min = String(-h);
        el.max = String(h);
        el.step = String(h / 100);
      }
    });
    this.show([]);
  }

  /** The current view document (for the view plane); its clip sets the handles. */
  setView(view, fromHost = false) {
    this.view = view;
    if (fromHost) this.show(view?.clip || []);
  }

  /** Handles and the view-plane flag from a list of planes (e.g. another client's). */
  show(planes) {
    const lo = this.half.map((h) => -h);
    const hi = [...this.half];
    this.viewPlane = null;
    for (const p of planes) {
      const axis = p.slice(0, 3).findIndex((c) => Math.abs(c) === 1);
      const single = axis >= 0 && p.slice(0, 3).filter((c) => c !== 0).length === 1;
      if (single && p[axis] < 0) lo[axis] = Math.max(lo[axis], -p[3]);
      else if (single) hi[axis] = Math.min(hi[axis], p[3]);
      else this.viewPlane = [...p];
    }
    AXES.forEach((axis, i) => {
      $(`clip-${axis}-min`).value = String(lo[i]);
      $(`clip-${axis}-max`).value = String(hi[i]);
      this.label(axis);
    });
    $("clip-view-state").textContent = this.viewPlane ? "on" : "off";
  }

  label(axis) {
    const lo = Number($(`clip-${axis}-min`).value);
    const hi = Number($(`clip-${axis}-max`).value);
    $(`clip-${axis}-out`).textContent = `${lo.toFixed(2)} .. ${hi.toFixed(2)}`;
  }

  /** The planes the panel stands for, slabs first (x min, x max, y min, ...). */
  planes() {
    const out = [];
    AXES.forEach((axis, i) => {
      const h = this.half[i];
      const eps = h * 1e-4; // a handle left at the face clips nothing
      const lo = Number($(`clip-${axis}-min`).value);
      const hi = Number($(`clip-${axis}-max`).value);
      const n = [0, 0, 0];
      if (lo > -h + eps) {
        n[i] = -1;
        out.push([...n, r6(-lo)]);
      }
      if (hi < h - eps) {
        n[i] = 1;
        out.push([...n, r6(hi)]);
      }
    });
    if (this.viewPlane) out.push([...this.viewPlane]);
    return out;
  }

  edited(axis, end, final) {
    const min = $(`clip-${axis}-min`);
    const max = $(`clip-${axis}-max`);
    // The handles never cross: the one moved pushes the other.
    if (Number(min.value) > Number(max.value)) {
      if (end === "min") max.value = min.value;
      else min.value = max.value;
    }
    this.label(axis);
    this.emit(final);
  }

  clipAtView() {
    if (!this.view) return;
    const { forward } = basis(this.view);
    const c = this.view.center;
    const d = forward[0] * c[0] + forward[1] * c[1] + forward[2] * c[2];
    this.viewPlane = [r6(-forward[0]), r6(-forward[1]), r6(-forward[2]), r6(-d)];
    $("clip-view-state").textContent = "on";
    this.emit(true);
  }

  reset() {
    this.show([]);
    this.emit(true);
  }

  emit(final) {
    const planes = this.planes();
    if (planes.length > MAX_PLANES) {
      this.onError(`at most ${MAX_PLANES} clip planes; this panel now has ${planes.length}`);
      return;
    }
    this.onEdit(planes, final);
  }
}
