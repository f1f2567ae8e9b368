// The lit-sphere picker of the selected set (docs/style.md, "Lit sphere"): the
// built-in spheres, the set's own image when it has one (a path or an upload),
// and an upload of a PNG through the gateway (a "sphere" message,
// cluster/web/spheres.py). The gateway's reply names the upload; the set then
// takes that name like any other style edit, so a refused upload changes nothing.

const $ = (id) => document.getElementById(id);

/** The built-in spheres (cluster/style/spheres.py BUILTINS). */
export const BUILTINS = ["clay", "metal", "toon", "gooch"];

const OFF = { enabled: false, image: "clay", pixels: null };

/** The menu's text for an image: uploads and paths shortened. */
function label(image) {
  if (BUILTINS.includes(image)) return image;
  if (image.startsWith("upload:")) return `uploaded ${image.slice(7, 13)}`;
  return image.split(/[\\/]/).pop();
}

/** Base64 of bytes, in chunks (String.fromCharCode takes a bounded argument list). */
function base64(bytes) {
  let text = "";
  for (let i = 0; i < bytes.length; i += 0x8000) {
    text += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  }
  return btoa(text);
}

export class SpherePicker {
  constructor(panels) {
    this.panels = panels;
    this.send = () => {}; // main.js: sends a page message to the gateway
    this.pending = new Map(); // upload id -> index of the set it is for
    this.nextId = 1;
    this.enabled = $("sphere-enabled");
    this.image = $("sphere-image");
    this.file = $("sphere-file");
    this.enabled.addEventListener("change", () => this._edit({ enabled: this.enabled.checked }));
    this.image.addEventListener("change", () => this._edit({ image: this.image.value, pixels: null }));
    this.file.addEventListener("change", () => this._upload());
  }

  _sphere(set) {
    return set.lit_sphere ?? OFF;
  }

  _edit(fields, index = this.panels.selected) {
    const set = this.panels.style.sets[index];
    set.lit_sphere = { ...this._sphere(set), ...fields };
    this.panels._emit(true);
    this.refresh();
  }

  /** Show the selected set's sphere (the menu holds the built-ins and its own image). */
  refresh() {
    const s = this._sphere(this.panels.set);
    this.enabled.checked = Boolean(s.enabled);
    const names = BUILTINS.includes(s.image) ? BUILTINS : [...BUILTINS, s.image];
    if ([...this.image.options].map((o) => o.value).join("\n") !== names.join("\n")) {
      this.image.replaceChildren(...names.map((n) => new Option(label(n), n)));
    }
    this.panels._setValue(this.image, s.image);
  }

  async _upload() {
    const file = this.file.files?.[0];
    if (!file) return;
    const bytes = new Uint8Array(await file.arrayBuffer());
    this.file.value = ""; // choosing the same file again uploads it again
    const id = this.nextId++;
    this.pending.set(id, this.panels.selected);
    this.send({ type: "sphere", id, png: base64(bytes) });
  }

  /** The gateway's reply to an upload: the set it was for takes the image, switched on. */
  receive(msg) {
    const index = this.pending.get(msg.id);
    this.pending.delete(msg.id);
    if (index === undefined || !this.panels.style || index >= this.panels.style.sets.length) return;
    this._edit({ enabled: true, image: msg.image, pixels: null }, index);
  }

  failed(msg) {
    this.pending.delete(msg.id);
  }
}
