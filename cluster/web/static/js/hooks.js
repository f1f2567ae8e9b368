// The test hooks (window.__npr): the page's state and counters, read by the
// browser tests. main.js adds the functions that ask the modules
// (statePending, idle, pixelStats).

export function createHooks() {
  return {
    state: "connecting",
    connected: false,
    progress: null, // the service's start-up state while it starts ({state, fraction, message})
    progressStates: [], // every start-up state shown, in order
    hello: null,
    stateVersion: null,
    frameCount: 0,
    framesDropped: 0,
    lastFrameHash: null,
    lastFrame: null,
    drafts: 0,
    stills: 0,
    qualities: [], // {label, kind, busy, jpeg, width, height} of each frame shown (the newest 500)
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
    stateDeferrals: 0, // times another client's state waited for input to settle
  };
}
