// Session documents (docs/contract.md#session-document) on the page: save
// one as a JSON file, load one from a file or from the link's fragment, and
// "copy link" (the session deflated and base64url-encoded after
// `#session=`). Loading sends the document as it is to the gateway, which
// checks it whole with the same validators as `render --session`, fits it to
// the served volume and applies it (cluster/web/sessions.py): a corrupt or
// foreign document changes nothing, and the page says why.
//
// The fragment is never sent to any server and holds no secret: the link is
// the page's own address (its ?token= still decides who may connect) plus
// the session.

import { clone } from "./util.js";

export const FORMAT = "npr-cluster-session";
export const VERSION = 1;
const FRAGMENT_KEY = "session=";
const $ = (id) => document.getElementById(id);

/** The session's `volume` field from the hello's volume map. */
export function volumeOf(volume) {
  if (!volume || typeof volume.id !== "string") return null;
  const out = { id: volume.id, name: String(volume.name || ""), source: String(volume.source || "") };
  if (Array.isArray(volume.shape_zyx)) out.shape_zyx = volume.shape_zyx;
  if (Array.isArray(volume.world_size_xyz)) out.world_size_xyz = volume.world_size_xyz;
  return out;
}

/** A session document of these parts; of a time series, `time` says its step
 * (the view's `time`, the step on screen) at the top as well. */
export function makeSession(volume, view, style) {
  const doc = { format: FORMAT, version: VERSION };
  const vol = volumeOf(volume);
  if (vol) doc.volume = vol;
  doc.view = clone(view);
  doc.style = clone(style);
  if ((volume?.steps ?? 1) > 1 && Number.isInteger(view.time)) doc.time = view.time;
  return doc;
}

function toBase64Url(bytes) {
  let bin = "";
  for (let i = 0; i < bytes.length; i += 0x8000) bin += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(bin).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
}

function fromBase64Url(text) {
  if (!/^[A-Za-z0-9_-]*$/.test(text)) throw new Error("it is not base64url text");
  const b64 = text.replace(/-/g, "+").replace(/_/g, "/") + "=".repeat((4 - (text.length % 4)) % 4);
  let bin;
  try {
    bin = atob(b64);
  } catch {
    throw new Error("it is not base64url text");
  }
  return Uint8Array.from(bin, (c) => c.charCodeAt(0));
}

async function pipe(bytes, stream) {
  return new Uint8Array(await new Response(new Blob([bytes]).stream().pipeThrough(stream)).arrayBuffer());
}

/** The fragment (without '#') that carries `session`: deflate-raw, then base64url. */
export async function encodeFragment(session) {
  const bytes = new TextEncoder().encode(JSON.stringify(session));
  return FRAGMENT_KEY + toBase64Url(await pipe(bytes, new CompressionStream("deflate-raw")));
}

/** The session in a location hash (`#session=...`), null when it has none;
 * an Error saying what is wrong with a corrupt one. */
export async function decodeFragment(hash) {
  const text = (hash || "").replace(/^#/, "");
  if (!text.startsWith(FRAGMENT_KEY)) return null;
  const packed = fromBase64Url(text.slice(FRAGMENT_KEY.length));
  let json;
  try {
    json = new TextDecoder("utf-8", { fatal: true }).decode(await pipe(packed, new DecompressionStream("deflate-raw")));
  } catch {
    throw new Error("it is not a compressed session (a cut or altered link?)");
  }
  try {
    return JSON.parse(json);
  } catch (err) {
    throw new Error(`it is not JSON: ${err.message}`);
  }
}

export class SessionFiles {
  /** current(): the page's session document (null before the hello);
   * load(doc, origin): send a document to load. */
  constructor({ hooks, status, current, load }) {
    this.hooks = hooks;
    this.status = status;
    this.current = current;
    this.load = load;
    this.reading = false; // a file or link is being read (not yet sent)
    this.linkApplied = false;
    $("session-save").addEventListener("click", () => this.save());
    $("session-load").addEventListener("change", (ev) => this._loadFile(ev));
    $("session-link").addEventListener("click", () => this.copyLink());
  }

  save() {
    const doc = this.current();
    if (!doc) return;
    const blob = new Blob([JSON.stringify(doc, null, 2) + "\n"], { type: "application/json" });
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "session.json";
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  async _loadFile(ev) {
    const file = ev.target.files[0];
    ev.target.value = "";
    if (!file) return;
    const origin = `session file ${file.name}`;
    this.reading = true;
    let doc;
    try {
      doc = JSON.parse(await file.text());
    } catch (err) {
      this.status.showError(`${origin} is not JSON: ${err.message}; nothing loaded`, { request: "session" });
      return;
    } finally {
      this.reading = false;
    }
    this.load(doc, origin);
  }

  /** The page's address with the session in its fragment: shown, copied, kept in the hooks. */
  async copyLink() {
    const doc = this.current();
    if (!doc) return null;
    const url = new URL(location.href);
    url.hash = await encodeFragment(doc);
    const link = url.toString();
    this.hooks.link = link;
    const out = $("session-link-text");
    out.value = link;
    out.hidden = false;
    try {
      await navigator.clipboard.writeText(link);
      this.status.info("link copied");
    } catch {
      out.select(); // no clipboard here (an http page, no permission): copy it by hand
      this.status.info("link below (select and copy)");
    }
    return link;
  }

  /** After the first hello: the session in the page's own link, if any (once). */
  async applyLink() {
    if (this.linkApplied) return;
    this.linkApplied = true;
    this.reading = true;
    let doc;
    try {
      doc = await decodeFragment(location.hash);
    } catch (err) {
      this.status.showError(`the link's session cannot be read: ${err.message}; nothing loaded`, { request: "session" });
      return;
    } finally {
      this.reading = false;
    }
    if (!doc) return;
    // Loaded once: a reload shows the shared state as it is by then, not the link again.
    if (this.load(doc, "the link's session")) window.history.replaceState(null, "", location.pathname + location.search);
  }
}
