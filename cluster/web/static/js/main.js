// The page: one WebSocket to the gateway, a canvas of streamed frames, mouse
// navigation, the style panels and a status line. This module builds the
// parts, hands each the objects it needs and routes the gateway's messages:
//
//   connection.js  WebSocket, input numbering, reconnect
//   frames.js      decode and draw frames, ack, latency samples, fps
//   inputs.js      view/style inputs, the still request, inputs answered
//   others.js      other clients' state, applied once input has settled
//   navigation.js  drag / pan / zoom / reset on the canvas (camera.js maths)
//   stylefiles.js  presets, save and load JSON; presetmenu.js  the presets' pictures
//   layout.js      the image fills what the sidebar leaves; the render size follows it
//   shortcuts.js   keys for the `actions` below, and the help overlay (?)
//   session.js     session documents: save, load, the "copy link" fragment
//   history.js     undo / redo over the page's sessions; capture.js  PNG captures
//   panels.js, clip.js  the style and clip panels; status.js the status line
//   timebar.js     a time series' slider, play / pause, rate, loop, mode, step readout
//
// The page's documents live in `state` (below): the view it shows, its first
// view, and the style and view the host last accepted. Inputs are sent as
// "draft"; 300 ms after the last input the page asks for the final "still".
//
// Test hooks: window.__npr (state, counters, last frame identity) and
// data-testid attributes on the controls.

import { Capture } from "./capture.js";
import { ClipPanel } from "./clip.js";
import { Connection } from "./connection.js";
import { FrameView, parseFrame } from "./frames.js";
import { History } from "./history.js";
import { createHooks } from "./hooks.js";
import { Inputs, STILL_DELAY_MS } from "./inputs.js";
import { Layout } from "./layout.js";
import { Navigation } from "./navigation.js";
import { OtherClients } from "./others.js";
import { StylePanels } from "./panels.js";
import { PresetMenu } from "./presetmenu.js";
import { SessionFiles, makeSession } from "./session.js";
import { Shortcuts } from "./shortcuts.js";
import { Status } from "./status.js";
import { StyleFiles } from "./stylefiles.js";
import { TimeBar } from "./timebar.js";
import { clone } from "./util.js";

const params = new URLSearchParams(location.search);
const token = params.get("token") || "";
const sizeParam = /^(\d+)x(\d+)$/.exec(params.get("size") || "");
const wsUrl = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws?token=${encodeURIComponent(token)}`;

const hooks = createHooks();
window.__npr = hooks;
const state = {
  view: null, // the view this page shows and edits
  initialView: null, // the first one (double-click goes back to it)
  accepted: null, // the style the host last accepted
  acceptedView: null, // ... and view
};
const canvas = document.getElementById("view");
const status = new Status(hooks);
const conn = new Connection({ url: wsUrl, hooks, status, onJson, onFrame, onClose: () => frames.dropWaiting() });
// An edit is the whole style, or a merge patch of it (`patch`: the 2-D transfer's sets).
const panels = new StylePanels({ onEdit: (style, final, patch) => inputs.sendStyle(patch ?? style, !final, Boolean(patch)) });
panels.sphere.send = (msg) => conn.send(msg); // sphere uploads (sphere.js)
const clip = new ClipPanel({
  onEdit: (planes, final) => state.view && inputs.sendViewPatch({ clip: planes }, !final),
  onError: (message) => status.showError(message, { request: "clip" }),
});
const inputs = new Inputs({ state, hooks, conn, clip });
const nav = new Navigation({ canvas, state, inputs, clip });
const timebar = new TimeBar({ hooks, conn, inputs, state });
const files = new StyleFiles({ state, status, inputs });
const presetMenu = new PresetMenu({ conn, inputs, hooks });
// The render size follows the image's box (debounced), unless the URL fixes it.
const layout = new Layout({
  hooks,
  fixed: sizeParam ? [Number(sizeParam[1]), Number(sizeParam[2])] : null,
  onSize: (size) => {
    const now = state.view?.size;
    if (!hooks.connected || !state.view || (now?.[0] === size[0] && now?.[1] === size[1])) return false;
    inputs.sendViewPatch({ size }, false);
    return true;
  },
});
/** The page's session document now (the style as the panels show it). */
const currentSession = () =>
  state.view && state.accepted ? makeSession(hooks.hello?.volume, state.view, panels.style ?? state.accepted) : null;
/** Load a session document (the gateway checks and fits it); false when not sent. */
const loadSession = (doc, origin) => conn.send({ type: "session", session: doc, origin, t: performance.now() });
const sessions = new SessionFiles({ hooks, status, current: currentSession, load: loadSession });
const capture = new Capture({ hooks, status, conn, session: currentSession });
const others = new OtherClients({
  hooks,
  settleMs: STILL_DELAY_MS,
  inputBusy: () => nav.dragging || inputs.stillPending || files.reading || sessions.reading || inputs.unanswered,
  applyStyle: (style) => {
    state.accepted = style;
    hooks.style = clone(style);
    panels.setStyle(style, false, true);
  },
  applyView: (view) => {
    state.view = clone(view);
    hooks.view = state.view;
    clip.setView(state.view, true);
  },
});
const frames = new FrameView({
  canvas,
  hooks,
  status,
  conn,
  onHandled: (n) => inputs.markHandled(n),
  pointerBusy: () => others.pointerHeld || nav.dragging,
  onShown: (header) => timebar.shown(header),
});

const history = new History({
  hooks,
  current: () => (state.view && state.accepted ? { view: state.view, style: state.accepted } : null),
  settled: () =>
    hooks.connected && !others.pointerHeld && !nav.dragging && !inputs.stillPending && !inputs.unanswered && !files.reading && !sessions.reading,
  apply: ({ view, style }) =>
    loadSession(makeSession(hooks.hello?.volume, { ...view, size: state.view.size, time: state.view.time }, style), "undo"),
});
/** What the buttons and keys do (shortcuts map keys to these). */
const actions = {
  undo: () => history.undo(),
  redo: () => history.redo(),
  capture: () => capture.capture(),
  saveSession: () => sessions.save(),
  copyLink: () => sessions.copyLink(),
  resetView: () => nav.reset(),
  toggleSidebar: () => layout.toggleSidebar(),
};
hooks.actions = actions;
document.getElementById("undo").addEventListener("click", actions.undo);
document.getElementById("redo").addEventListener("click", actions.redo);
// Constructed after History, whose own Ctrl+Z handler then comes first (and this one
// leaves a key already taken alone).
new Shortcuts({ actions, hooks });

/** The settled session is the history's current entry (an edit has become a step). */
hooks.historyTaken = () => history.taken();
/** True while another client's state waits for input to settle. */
hooks.statePending = () => others.statePending;
/** True when every input sent is handled and the frame on screen is the final still
 * (the host's last refinement pass). */
hooks.idle = () => {
  const final = !hooks.lastFrame || hooks.lastFrame.final !== false;
  return hooks.connected && !inputs.stillPending && !frames.busy && !files.reading && !sessions.reading && !inputs.unanswered && final;
};
/** Pixel statistics of the canvas (for "is it blank?" checks). */
hooks.pixelStats = () => frames.pixelStats();

/** A binary message: a capture's PNG, or a frame of the stream. */
function onFrame(buffer) {
  const frame = parseFrame(buffer);
  if (frame.header.capture !== undefined) capture.receive(frame);
  else frames.receive(buffer);
}

function onJson(msg) {
  switch (msg.type) {
    case "status":
      status.info(msg.message);
      break;
    case "progress":
      status.progress(msg);
      break;
    case "hello":
      onHello(msg);
      break;
    case "state":
      others.receive(msg);
      break;
    case "style":
      state.accepted = msg.style;
      hooks.style = clone(msg.style);
      hooks.stateVersion = Math.max(hooks.stateVersion ?? 0, msg.version ?? 0);
      others.ownStyle(msg.version);
      // Refresh the panels only when no newer edit of ours is on its way.
      if (msg.source === "preset" || msg.sid === undefined || inputs.isNewestEdit(msg.sid)) {
        panels.setStyle(msg.style);
        status.clearError();
      }
      break;
    case "view":
      hooks.view = msg.view;
      state.acceptedView = msg.view;
      others.ownView(msg.version);
      break;
    case "session":
      // The gateway applied a loaded session (its "style" and "view" replies came first).
      history.applied();
      if (msg.ok && state.acceptedView) {
        state.view = clone(state.acceptedView);
        hooks.view = state.view;
        clip.setView(state.view, true);
        panels.setStyle(state.accepted, true);
      }
      if (msg.note) status.showError(msg.note, { request: "session", code: "another_volume" });
      break;
    case "sphere":
      panels.sphere.receive(msg);
      break;
    case "thumbnail":
      presetMenu.receive(msg);
      break;
    case "playback":
      timebar.onPlayback(msg.playback, msg.reply === true);
      break;
    case "done":
      inputs.markHandled(msg.input_n);
      break;
    case "error":
      status.showError(msg.message, { request: msg.request, code: msg.code, field: msg.field });
      if ((msg.request === "style" || msg.request === "preset") && state.accepted) {
        // The host keeps its previous style; so do the panels.
        inputs.dropEditsInFlight();
        panels.setStyle(state.accepted, true);
      }
      // The host keeps its previous view (e.g. refused clip planes); so does the page.
      if (msg.request === "view") inputs.restoreView();
      // A refused session changed nothing; a refused capture is forgotten.
      if (msg.request === "session") history.applied();
      if (msg.request === "capture") capture.failed(msg);
      if (msg.request === "play") timebar.refused();
      if (msg.request === "sphere") panels.sphere.failed(msg);
      if (msg.fatal) {
        status.progress(null);
        status.setConn("closed");
      }
      break;
    default:
      status.showError(`unknown message from the gateway: ${JSON.stringify(msg).slice(0, 120)}`);
  }
}

function onHello(msg) {
  status.progress(null); // the service is ready
  if (conn.open) status.setConn("open");
  if (conn.hello()) {
    hooks.reconnects += 1;
    status.clearError(); // the errors of the outage stay in __npr.errors
  }
  // Inputs sent on an old connection are lost with it; frames start afresh
  // (a restarted service counts versions from the beginning again).
  inputs.resetHandled(conn.inputN);
  frames.reset();
  others.reset(msg.version ?? 0);
  hooks.hello = msg;
  state.accepted = msg.style;
  hooks.style = clone(msg.style);
  hooks.stateVersion = msg.version;
  const view = clone(msg.view);
  state.view = view;
  state.acceptedView = clone(msg.view);
  const size = layout.wanted(); // the URL's size, or what the image's box wants
  const resize = view.size?.[0] !== size[0] || view.size?.[1] !== size[1];
  view.size = size;
  if (!state.initialView) state.initialView = clone(view);
  panels.setVolume(msg.volume);
  panels.setStyle(msg.style);
  clip.setVolume(msg.volume);
  clip.setView(view, true);
  timebar.setVolume(msg.volume, msg.playback, view);
  // Space plays and pauses a series; elsewhere the help lists it as not available.
  if (timebar.series) actions.togglePlay = () => timebar.toggle();
  else delete actions.togglePlay;
  files.setPresets(msg.presets);
  presetMenu.setPresets(msg.presets);
  status.info(`${msg.server || "host"} · ${msg.workers ?? "?"} workers · ${msg.strategy || ""}`);
  if (resize) inputs.sendView(false);
  conn.send({ type: "still" });
  capture.setDefaults(view, msg.style);
  sessions.applyLink(); // a link's session, once, over the state the host has
}

conn.connect();
