// The preset menu with pictures: a small still of each preset on the current
// volume, asked of the gateway the first time the menu is opened
// ({"type": "thumbnails", "size": N}; cluster/web/thumbnails.py renders each
// once per volume and size and caches it). Each picture arrives as its own
// {"type": "thumbnail", "name", "image": "data:image/jpeg;..."} message; a
// click applies that preset (the host builds it for the volume, as the
// preset <select> beside it does).

/** Side of the pictures asked for, in image pixels (shown at half that in CSS pixels). */
export const THUMBNAIL_SIZE = 96;
const $ = (id) => document.getElementById(id);

export class PresetMenu {
  constructor({ conn, inputs, hooks }) {
    this.conn = conn;
    this.inputs = inputs;
    this.hooks = hooks;
    this.menu = $("preset-menu");
    this.grid = $("preset-gallery");
    this.names = [];
    this.asked = false; // thumbnails asked for on this connection
    this.hooks.thumbnails = { asked: 0, received: 0 };
    this.menu.addEventListener("toggle", () => this._opened());
  }

  /** The presets of a new hello: one button each, pictures asked again when open. */
  setPresets(names) {
    this.names = [...(names || [])];
    this.asked = false;
    const buttons = this.names.map((name) => {
      const b = document.createElement("button");
      b.type = "button";
      b.className = "preset-thumb";
      b.dataset.testid = "preset-thumb";
      b.dataset.preset = name;
      b.title = `apply the preset ${name}`;
      const img = document.createElement("img");
      img.alt = name;
      img.width = THUMBNAIL_SIZE / 2;
      img.height = THUMBNAIL_SIZE / 2;
      const label = document.createElement("span");
      label.textContent = name;
      b.append(img, label);
      b.addEventListener("click", () => {
        this.inputs.sendPreset(name);
        this.menu.open = false;
      });
      return b;
    });
    this.grid.replaceChildren(...buttons);
    this._opened();
  }

  /** One preset's picture from the gateway. */
  receive(msg) {
    const button = [...this.grid.children].find((b) => b.dataset.preset === msg.name);
    if (!button || typeof msg.image !== "string" || !msg.image.startsWith("data:image/")) return;
    const img = button.querySelector("img");
    img.src = msg.image;
    img.dataset.loaded = "true";
    this.hooks.thumbnails.received += 1;
  }

  _opened() {
    if (!this.menu.open || this.asked || !this.names.length) return;
    if (this.conn.send({ type: "thumbnails", size: THUMBNAIL_SIZE })) {
      this.asked = true;
      this.hooks.thumbnails.asked += 1;
    }
  }
}
