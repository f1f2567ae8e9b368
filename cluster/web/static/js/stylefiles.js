// The style menu and files: a built-in preset (the host builds it for the
// volume), save JSON (the style the host last accepted), load JSON (sent as a
// whole style document; a file that is not JSON is reported here).

const $ = (id) => document.getElementById(id);

export class StyleFiles {
  /** `state.accepted` is the style the host last accepted. */
  constructor({ state, status, inputs }) {
    this.state = state;
    this.status = status;
    this.inputs = inputs;
    this.reading = false; // a style file is being read (not yet sent)
    $("preset").addEventListener("change", (ev) => this._preset(ev));
    $("save").addEventListener("click", () => this._save());
    $("load").addEventListener("change", (ev) => this._load(ev));
  }

  /** The preset menu's entries (names from the hello). */
  setPresets(names) {
    const sel = $("preset");
    sel.replaceChildren(new Option("(choose)", ""));
    for (const name of names || []) sel.append(new Option(name, name));
  }

  _preset(ev) {
    const name = ev.target.value;
    if (!name) return;
    this.inputs.sendPreset(name);
    ev.target.value = "";
  }

  _save() {
    const accepted = this.state.accepted;
    if (!accepted) return;
    const blob = new Blob([JSON.stringify(accepted, null, 2) + "\n"], { type: "application/json" });
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "style.json";
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  async _load(ev) {
    const file = ev.target.files[0];
    ev.target.value = "";
    if (!file) return;
    let doc;
    this.reading = true;
    try {
      doc = JSON.parse(await file.text());
    } catch (err) {
      this.status.showError(`style file ${file.name} is not JSON: ${err.message}`, { request: "load" });
      return;
    } finally {
      this.reading = false;
    }
    if (!doc || typeof doc !== "object" || Array.isArray(doc)) {
      this.status.showError(`style file ${file.name} must hold a JSON object`, { request: "load" });
      return;
    }
    this.inputs.sendStyle(doc, false);
  }
}
