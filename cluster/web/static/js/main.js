// The page: one WebSocket to the gateway, a canvas of streamed frames, mouse
// navigation, the style panels and a status line.
//
// Streaming: the gateway sends at most one frame at a time and waits for our
// ack; if a frame still arrives while the previous one is being decoded,
// only the newest is kept (stale ones are dropped, never queued). Inputs are
// sent as "draft" (lower JPEG quality); 300 ms after the last input the page
// asks for one full-quality "still" frame.
//
// Quality: each frame's header says what it is (the gateway fills it in from
// the host's): a "draft" (an interactive host's reduced grid and coarser
// spacing, or a fixed-quality host's frame at the draft JPEG quality) or a
// "still" pass k of N (an interactive host refines the still in passes and
// pushes each one). The status line shows it ("draft 1/4 · s2", "still 3/4");
// a draft smaller than the view is drawn scaled up to the canvas, which
// always has the view's true size.
//
// Other clients: the state is shared (last writer wins). When the gateway
// sees a version this page did not produce it sends a "state" message with
// the host's view and style; the page applies it once input has settled
// (no pointer held, no input in flight, no still pending), and only the
// parts (view, style) this page has not changed since.
//
// Reconnect: when an open WebSocket closes, the page retries after 1, 2, 4,
// 8, then every 10 s, showing the countdown in the status line and each
// failure in the error line; a new hello reloads the state. A retry refused
// with HTTP 403 (the gateway restarted with another token) stops the loop.
//
// Test hooks: window.__npr (state, counters, last frame identity) and
// data-testid attributes on the controls.

import { orbit, pan, zoom } from "./camera.js";
import { ClipPanel } from "./clip.js";
import { StylePanels } from "./panels.js";
import { clone, fnv1a, percentile } from "./util.js";

const STILL_DELAY_MS = 300;
const RETRY_FIRST_MS = 1000;
const RETRY_MAX_MS = 10000;
const LATENCY_WINDOW = 200;
const $ = (id) => document.getElementById(id);

const hooks = {
  state: "connecting",
  connected: false,
  hello: null,
  stateVersion: null,
  frameCount: 0,
  framesDropped: 0,
  lastFrameHash: null,
  lastFrame: null,
  drafts: 0,
  stills: 0,
  qualities: [], // {label, kind, busy} of each frame shown (the newest 500)
  style: null,
  view: null,
  errors: [],
  lastError: null,
  latency: { p50: null, p95: null, count: 0 },
  fps: 0,
  sent: 0,
  sentN: 0,
  handledN: 0,
  reconnects: 0, // successful reconnections (hellos after the first)
  retryInMs: null, // delay of the pending reconnect attempt
  external: 0, // states set by other clients applied to the panels/camera
  /** True while another client's state waits for input to settle. */
  statePending() {
    return Boolean(pendingState);
  },
  /** True when every input sent is handled and the frame on screen is the final still
   * (an interactive host's last refinement pass, or the full-quality frame). */
  idle() {
    const final = !hooks.lastFrame || hooks.lastFrame.final !== false;
    return (
      hooks.connected && !stillTimer && !decoding && !waiting && !reading && hooks.handledN >= hooks.sentN && final
    );
  },
  /** Pixel statistics of the canvas (for "is it blank?" checks). */
  pixelStats() {
    const c = $("view");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let sum = 0;
    let sum2 = 0;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 4) {
      const g = (d[i] + d[i + 1] + d[i + 2]) / 3;
      sum += g;
      sum2 += g * g;
      if (seen.size < 4096) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    }
    const n = d.length / 4;
    const mean = sum / n;
    return { mean, std: Math.sqrt(Math.max(0, sum2 / n - mean * mean)), distinct: seen.size, width: c.width, height: c.height };
  },
};
window.__npr = hooks;

// ------------------------------------------------------------------ status
function setConn(state, text = state) {
  hooks.state = state;
  hooks.connected = state === "open";
  const el = $("conn");
  el.textContent = text;
  el.className = `conn ${state}`;
}

function showError(message, detail = {}) {
  const entry = { message, ...detail, at: Date.now() };
  hooks.errors.push(entry);
  hooks.lastError = entry;
  const el = $("error");
  el.textContent = detail.request ? `${detail.request}: ${message}` : message;
  el.hidden = false;
  console.error("npr-cluster:", message, detail);
}

function clearError() {
  $("error").hidden = true;
}
$("error").addEventListener("click", clearError);

const fmtMs = (v) => (v === null || v === undefined ? "-" : v < 10 ? v.toFixed(1) : v.toFixed(0));

function renderTimings(stats) {
  const parts = [];
  for (const [stage, value] of Object.entries(stats || {})) {
    if (stage.includes("bytes")) continue; // sizes, not times
    const v = value && typeof value === "object" ? value.max : value;
    if (typeof v === "number") parts.push(`${stage} ${fmtMs(v * 1000)}`);
  }
  $("timings").textContent = parts.length ? `ms: ${parts.join(" · ")}` : "";
}

// ------------------------------------------------------------------ socket
const params = new URLSearchParams(location.search);
const token = params.get("token") || "";
const sizeParam = /^(\d+)x(\d+)$/.exec(params.get("size") || "");
const wsUrl = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws?token=${encodeURIComponent(token)}`;

let ws = null;
let initialView = null;
let view = null;
let accepted = null; // last style the host accepted
let acceptedView = null; // ... and view
let stillTimer = null;
let lastStyleSent = 0;
let inputN = 0; // counter of inputs sent; the gateway echoes the newest handled
let handledN = 0;

function send(msg) {
  if (!ws || ws.readyState !== WebSocket.OPEN) {
    // Acks and latency reports belong to the old connection: drop quietly.
    if (msg.type !== "ack" && msg.type !== "latency") {
      showError(`not connected (${hooks.state}); input not sent`);
    }
    return false;
  }
  if (msg.type !== "ack" && msg.type !== "latency") {
    inputN += 1;
    msg.n = inputN;
    hooks.sentN = inputN;
  }
  ws.send(JSON.stringify(msg));
  hooks.sent += 1;
  return true;
}

/** After any draft input: one full-quality frame once input pauses. */
function scheduleStill() {
  clearTimeout(stillTimer);
  stillTimer = setTimeout(() => {
    stillTimer = null;
    send({ type: "still" });
  }, STILL_DELAY_MS);
}

function markHandled(n) {
  if (typeof n === "number" && n > handledN) handledN = n;
  hooks.handledN = handledN;
}

function sendView(draft) {
  hooks.view = view;
  clip.setView(view);
  send({ type: "view", view, t: performance.now(), draft });
  if (draft) scheduleStill();
}

/** A merge patch over the view (the clip panel's planes). */
function sendViewPatch(patch, draft) {
  view = { ...view, ...patch };
  hooks.view = view;
  send({ type: "view", view: patch, patch: true, t: performance.now(), draft });
  if (draft) scheduleStill();
}

function sendStyle(style, draft, patch = false) {
  lastStyleSent += 1;
  send({ type: "style", style, patch, t: performance.now(), draft, sid: lastStyleSent });
  if (draft) scheduleStill();
}

const panels = new StylePanels({ onEdit: (style, final) => sendStyle(style, !final) });
const clip = new ClipPanel({
  onEdit: (planes, final) => view && sendViewPatch({ clip: planes }, !final),
  onError: (message) => showError(message, { request: "clip" }),
});

let everOpened = false; // a socket of this page has been open: worth retrying
let retries = 0; // failed or closed connections since the last hello
let helloSeen = false;

function connect() {
  setConn(everOpened ? "reconnecting" : "connecting", everOpened ? "reconnecting now" : "connecting");
  const sock = new WebSocket(wsUrl);
  ws = sock;
  let opened = false;
  sock.binaryType = "arraybuffer";
  sock.onopen = () => {
    opened = true;
    everOpened = true;
    setConn("open");
  };
  sock.onclose = (ev) => {
    if (ws !== sock) return;
    waiting = null; // frames of the old connection are not acked there any more
    if (opened) {
      showError(`connection closed (code ${ev.code}${ev.reason ? `: ${ev.reason}` : ""}); reconnecting`);
      scheduleReconnect();
    } else if (everOpened) {
      showError(`reconnect attempt ${retries} failed: the gateway does not answer`);
      probeThenReconnect();
    } else {
      setConn("closed");
      showError(`connection closed (code ${ev.code}${ev.reason ? `: ${ev.reason}` : ""})`);
    }
  };
  sock.onerror = () => {
    if (ws !== sock || everOpened) return; // onclose reports retries
    setConn("error");
    showError("WebSocket error (wrong token, or the gateway is down?)");
  };
  sock.onmessage = (ev) => {
    if (ws !== sock) return;
    try {
      if (typeof ev.data === "string") onJson(JSON.parse(ev.data));
      else onFrame(ev.data);
    } catch (err) {
      showError(`bad message from the gateway: ${err}`);
    }
  };
}

/** Wait 1, 2, 4, 8, then 10 s (counting down in the status line), then connect. */
function scheduleReconnect() {
  const delay = Math.min(RETRY_FIRST_MS * 2 ** retries, RETRY_MAX_MS);
  retries += 1;
  hooks.retryInMs = delay;
  const due = performance.now() + delay;
  const tick = () => {
    const left = due - performance.now();
    if (left <= 0) {
      hooks.retryInMs = null;
      connect();
      return;
    }
    setConn("reconnecting", `reconnecting in ${Math.ceil(left / 1000)} s`);
    setTimeout(tick, Math.min(left, 250));
  };
  tick();
}

/** A retry that never opened: 403 means the token is refused (stop), else retry. */
async function probeThenReconnect() {
  let status = null;
  try {
    status = (await fetch(wsUrl.replace(/^ws/, "http"), { cache: "no-store" })).status;
  } catch {
    status = null; // the gateway is down: keep trying
  }
  if (status === 403) {
    setConn("refused", "refused");
    showError("the gateway refuses this page's token (restarted with a new one?): open the URL it printed");
    return;
  }
  scheduleReconnect();
}

function onJson(msg) {
  switch (msg.type) {
    case "status":
      $("frame-info").textContent = msg.message;
      break;
    case "hello":
      onHello(msg);
      break;
    case "state":
      pendingState = msg;
      applyStateWhenSettled();
      break;
    case "style":
      accepted = msg.style;
      hooks.style = clone(msg.style);
      hooks.stateVersion = Math.max(hooks.stateVersion ?? 0, msg.version ?? 0);
      ownStyleVersion = Math.max(ownStyleVersion, msg.version ?? 0);
      // Refresh the panels only when no newer edit of ours is on its way.
      if (msg.source === "preset" || msg.sid === undefined || msg.sid === lastStyleSent) {
        panels.setStyle(msg.style);
        clearError();
      }
      break;
    case "view":
      hooks.view = msg.view;
      acceptedView = msg.view;
      ownViewVersion = Math.max(ownViewVersion, msg.version ?? 0);
      break;
    case "done":
      markHandled(msg.input_n);
      break;
    case "error":
      showError(msg.message, { request: msg.request, code: msg.code, field: msg.field });
      if ((msg.request === "style" || msg.request === "preset") && accepted) {
        // The host keeps its previous style; so do the panels.
        lastStyleSent += 1;
        panels.setStyle(accepted, true);
      }
      if (msg.request === "view" && acceptedView) {
        // The host keeps its previous view (e.g. refused clip planes); so does the page.
        view = clone(acceptedView);
        hooks.view = view;
        clip.setView(view, true);
      }
      if (msg.fatal) setConn("closed");
      break;
    default:
      showError(`unknown message from the gateway: ${JSON.stringify(msg).slice(0, 120)}`);
  }
}

function onHello(msg) {
  if (helloSeen) {
    hooks.reconnects += 1;
    clearError(); // the errors of the outage stay in __npr.errors
  }
  helloSeen = true;
  retries = 0;
  // Inputs sent on an old connection are lost with it; frames start afresh
  // (a restarted service counts versions from the beginning again).
  handledN = inputN;
  hooks.handledN = handledN;
  shownVersion = -Infinity;
  pendingState = null;
  ownStyleVersion = ownViewVersion = msg.version ?? 0;
  hooks.hello = msg;
  accepted = msg.style;
  hooks.style = clone(msg.style);
  hooks.stateVersion = msg.version;
  view = clone(msg.view);
  acceptedView = clone(msg.view);
  const resize = sizeParam && (view.size?.[0] !== Number(sizeParam[1]) || view.size?.[1] !== Number(sizeParam[2]));
  if (sizeParam) view.size = [Number(sizeParam[1]), Number(sizeParam[2])];
  if (!initialView) initialView = clone(view);
  panels.setVolume(msg.volume);
  panels.setStyle(msg.style);
  clip.setVolume(msg.volume);
  clip.setView(view, true);
  const sel = $("preset");
  sel.replaceChildren(new Option("(choose)", ""));
  for (const name of msg.presets || []) sel.append(new Option(name, name));
  $("frame-info").textContent = `${msg.server || "host"} · ${msg.workers ?? "?"} workers · ${msg.strategy || ""}`;
  if (resize) sendView(false);
  send({ type: "still" });
}

// ------------------------------------------------------------------ other clients' changes
let pendingState = null; // newest "state" from the gateway not applied yet
let stateTimer = null;
let ownStyleVersion = 0; // version of this page's newest accepted style edit
let ownViewVersion = 0; // ... and view change
const pointersDown = new Set(); // anywhere on the page: the canvas, a slider, a point

window.addEventListener("pointerdown", (ev) => pointersDown.add(ev.pointerId), true);
window.addEventListener("pointerup", (ev) => pointersDown.delete(ev.pointerId), true);
window.addEventListener("pointercancel", (ev) => pointersDown.delete(ev.pointerId), true);
// A release outside the window is never seen: a move without buttons ends it.
window.addEventListener("pointermove", (ev) => ev.buttons === 0 && pointersDown.delete(ev.pointerId), true);
window.addEventListener("blur", () => pointersDown.clear());

/** True while the user is in the middle of an input (not to be disturbed). */
function inputBusy() {
  return Boolean(pointersDown.size || drag || stillTimer || reading || hooks.sentN > hooks.handledN);
}

function applyStateWhenSettled() {
  if (!pendingState || stateTimer) return;
  if (inputBusy()) {
    stateTimer = setTimeout(() => {
      stateTimer = null;
      applyStateWhenSettled();
    }, STILL_DELAY_MS);
    return;
  }
  const msg = pendingState;
  pendingState = null;
  const version = msg.version ?? 0;
  hooks.stateVersion = Math.max(hooks.stateVersion ?? 0, version);
  let applied = false;
  // A part this page changed after that version is newer than the message.
  if (msg.style && version >= ownStyleVersion) {
    accepted = msg.style;
    hooks.style = clone(msg.style);
    panels.setStyle(msg.style, false, true);
    applied = true;
  }
  if (msg.view && version >= ownViewVersion) {
    view = clone(msg.view);
    hooks.view = view;
    clip.setView(view, true);
    applied = true;
  }
  if (applied) hooks.external += 1;
}

// ------------------------------------------------------------------ frames
const canvas = $("view");
const ctx2d = canvas.getContext("2d");
let decoding = false;
let waiting = null; // newest frame that arrived while decoding
let shownVersion = -Infinity; // state version of the frame on screen (this connection)
const shownAt = [];
const latencies = [];
let unreported = [];

function onFrame(buffer) {
  if (decoding) {
    if (waiting) {
      hooks.framesDropped += 1;
      ackFrame(waiting.header);
    }
    waiting = parseFrame(buffer);
    return;
  }
  showFrame(parseFrame(buffer));
}

function parseFrame(buffer) {
  const n = new DataView(buffer).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, n)));
  return { header, image: new Uint8Array(buffer, 4 + n) };
}

function ackFrame(header) {
  send({ type: "ack", seq: header.seq });
}

async function showFrame({ header, image }) {
  if (header.version < shownVersion) {
    hooks.framesDropped += 1; // older state than what is on screen
    ackFrame(header);
    return;
  }
  decoding = true;
  try {
    const type = header.encoding === "png" ? "image/png" : "image/jpeg";
    const bitmap = await createImageBitmap(new Blob([image], { type }));
    // The canvas has the view's true size; a small draft is scaled up to it.
    const w = header.true_width || bitmap.width;
    const h = header.true_height || bitmap.height;
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
    ctx2d.imageSmoothingEnabled = true;
    ctx2d.imageSmoothingQuality = "high";
    ctx2d.drawImage(bitmap, 0, 0, w, h);
    bitmap.close();
    const now = performance.now();
    hooks.frameCount += 1;
    hooks.lastFrameHash = fnv1a(image);
    hooks.lastFrame = header;
    shownVersion = header.version;
    hooks.stateVersion = Math.max(hooks.stateVersion ?? 0, header.version ?? 0);
    if (header.draft) hooks.drafts += 1;
    else hooks.stills += 1;
    showQuality(header);
    if (typeof header.input_t === "number") {
      const ms = now - header.input_t;
      latencies.push(ms);
      unreported.push(Math.round(ms * 100) / 100);
      if (latencies.length > LATENCY_WINDOW) latencies.shift();
      hooks.latency = { p50: percentile(latencies, 50), p95: percentile(latencies, 95), count: latencies.length };
      $("latency").textContent = `latency p50 ${fmtMs(hooks.latency.p50)} / p95 ${fmtMs(hooks.latency.p95)} ms`;
    }
    shownAt.push(now);
    while (shownAt.length && now - shownAt[0] > 2000) shownAt.shift();
    hooks.fps = shownAt.length > 1 ? ((shownAt.length - 1) * 1000) / (now - shownAt[0]) : 0;
    $("fps").textContent = `${hooks.fps.toFixed(1)} fps`;
    $("version").textContent = `v ${header.version}`;
    const sent = header.width !== w || header.height !== h ? ` (sent ${header.width}x${header.height})` : "";
    const enc = header.encoding === "png" ? "png" : `q${header.quality}`;
    $("frame-info").textContent =
      `${w}x${h}${sent} · ${(header.bytes / 1024).toFixed(1)} kB · ${enc}${header.draft ? " draft" : ""}`;
    renderTimings(header.stats);
  } catch (err) {
    showError(`could not decode frame ${header.seq}: ${err}`);
  } finally {
    decoding = false;
    markHandled(header.input_n);
    ackFrame(header);
  }
  if (waiting) {
    const next = waiting;
    waiting = null;
    showFrame(next);
  }
}

/** The frame's quality in the status line, and in the test hooks' log. */
function showQuality(header) {
  const label = header.label || (header.draft ? "draft" : "still");
  const el = $("quality");
  el.textContent = label;
  el.className = `quality ${header.draft ? "draft" : "still"}`;
  hooks.qualities.push({ label, kind: header.draft ? "draft" : "still", busy: Boolean(pointersDown.size || drag) });
  if (hooks.qualities.length > 500) hooks.qualities.shift();
}

setInterval(() => {
  if (unreported.length && ws && ws.readyState === WebSocket.OPEN) {
    send({ type: "latency", samples: unreported });
    unreported = [];
  }
}, 1000);

// ------------------------------------------------------------------ navigation
let drag = null;
canvas.addEventListener("pointerdown", (ev) => {
  if (!view || ev.button !== 0) return;
  drag = { x: ev.clientX, y: ev.clientY, pan: ev.shiftKey };
  canvas.setPointerCapture(ev.pointerId);
});
canvas.addEventListener("pointermove", (ev) => {
  if (!drag) return;
  const r = canvas.getBoundingClientRect();
  const k = canvas.height / Math.max(1, r.height); // CSS px -> canvas px
  const dx = (ev.clientX - drag.x) * k;
  const dy = (ev.clientY - drag.y) * k;
  if (dx === 0 && dy === 0) return;
  drag.x = ev.clientX;
  drag.y = ev.clientY;
  view = drag.pan || ev.shiftKey ? pan(view, dx, dy, canvas.height) : orbit(view, dx, dy, canvas.height);
  sendView(true);
});
const endDrag = (ev) => {
  if (!drag) return;
  drag = null;
  if (canvas.hasPointerCapture(ev.pointerId)) canvas.releasePointerCapture(ev.pointerId);
};
canvas.addEventListener("pointerup", endDrag);
canvas.addEventListener("pointercancel", endDrag);
canvas.addEventListener(
  "wheel",
  (ev) => {
    if (!view) return;
    ev.preventDefault();
    view = zoom(view, ev.deltaY);
    sendView(true);
  },
  { passive: false },
);
canvas.addEventListener("dblclick", () => {
  if (!initialView) return;
  view = clone(initialView);
  clip.setView(view, true); // the first view's planes on the handles too
  sendView(false);
});

// ------------------------------------------------------------------ presets and files
$("preset").addEventListener("change", (ev) => {
  const name = ev.target.value;
  if (!name) return;
  send({ type: "preset", name, t: performance.now() });
  ev.target.value = "";
});

$("save").addEventListener("click", () => {
  if (!accepted) return;
  const blob = new Blob([JSON.stringify(accepted, null, 2) + "\n"], { type: "application/json" });
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = "style.json";
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
});

let reading = false; // a style file is being read (not yet sent)
$("load").addEventListener("change", async (ev) => {
  const file = ev.target.files[0];
  ev.target.value = "";
  if (!file) return;
  let doc;
  reading = true;
  try {
    doc = JSON.parse(await file.text());
  } catch (err) {
    showError(`style file ${file.name} is not JSON: ${err.message}`, { request: "load" });
    return;
  } finally {
    reading = false;
  }
  if (!doc || typeof doc !== "object" || Array.isArray(doc)) {
    showError(`style file ${file.name} must hold a JSON object`, { request: "load" });
    return;
  }
  sendStyle(doc, false);
});

connect();
