// The WebSocket to the gateway: connect, send (numbering the inputs), reconnect.
//
// Reconnect: when an open WebSocket closes, the page retries after 1, 2, 4,
// 8, then every 10 s, showing the countdown in the status line and each
// failure in the error line; a new hello reloads the state. A retry refused
// with HTTP 403 (the gateway restarted with another token) stops the loop.
// A page whose very first connection fails (e.g. a wrong token) does not retry.

const RETRY_FIRST_MS = 1000;
const RETRY_MAX_MS = 10000;

export class Connection {
  /** onJson(msg) and onFrame(buffer) get the gateway's messages; onClose() runs
   * when this page's open socket closes (its frames are not acked there any more). */
  constructor({ url, hooks, status, onJson, onFrame, onClose }) {
    this.url = url;
    this.hooks = hooks;
    this.status = status;
    this.onJson = onJson;
    this.onFrame = onFrame;
    this.onClose = onClose;
    this.ws = null;
    this.everOpened = false; // a socket of this page has been open: worth retrying
    this.retries = 0; // failed or closed connections since the last hello
    this.helloSeen = false;
    this.inputN = 0; // counter of inputs sent; the gateway echoes the newest handled
  }

  get open() {
    return Boolean(this.ws && this.ws.readyState === WebSocket.OPEN);
  }

  /** Send one message; inputs (not acks, latency reports, captures, thumbnail
   * requests or plays, which the gateway answers apart) get the next input number. */
  send(msg) {
    if (!this.open) {
      // Acks and latency reports belong to the old connection: drop quietly.
      if (msg.type !== "ack" && msg.type !== "latency") {
        this.status.showError(`not connected (${this.hooks.state}); input not sent`);
      }
      return false;
    }
    if (!["ack", "latency", "capture", "thumbnails", "play"].includes(msg.type)) {
      this.inputN += 1;
      msg.n = this.inputN;
      this.hooks.sentN = this.inputN;
    }
    this.ws.send(JSON.stringify(msg));
    this.hooks.sent += 1;
    return true;
  }

  /** A hello arrived; true when it follows an earlier one (this page reconnected). */
  hello() {
    const again = this.helloSeen;
    this.helloSeen = true;
    this.retries = 0;
    return again;
  }

  connect() {
    const status = this.status;
    const everOpened = this.everOpened;
    status.setConn(everOpened ? "reconnecting" : "connecting", everOpened ? "reconnecting now" : "connecting");
    const sock = new WebSocket(this.url);
    this.ws = sock;
    let opened = false;
    sock.binaryType = "arraybuffer";
    sock.onopen = () => {
      opened = true;
      this.everOpened = true;
      status.setConn("open");
    };
    sock.onclose = (ev) => {
      if (this.ws !== sock) return;
      this.onClose();
      const why = `code ${ev.code}${ev.reason ? `: ${ev.reason}` : ""}`;
      if (opened) {
        status.showError(`connection closed (${why}); reconnecting`);
        this._scheduleReconnect();
      } else if (this.everOpened) {
        status.showError(`reconnect attempt ${this.retries} failed: the gateway does not answer`);
        this._probeThenReconnect();
      } else {
        status.setConn("closed");
        status.showError(`connection closed (${why})`);
      }
    };
    sock.onerror = () => {
      if (this.ws !== sock || this.everOpened) return; // onclose reports retries
      status.setConn("error");
      status.showError("WebSocket error (wrong token, or the gateway is down?)");
    };
    sock.onmessage = (ev) => {
      if (this.ws !== sock) return;
      try {
        if (typeof ev.data === "string") this.onJson(JSON.parse(ev.data));
        else this.onFrame(ev.data);
      } catch (err) {
        status.showError(`bad message from the gateway: ${err}`);
      }
    };
  }

  /** Wait 1, 2, 4, 8, then 10 s (counting down in the status line), then connect. */
  _scheduleReconnect() {
    const delay = Math.min(RETRY_FIRST_MS * 2 ** this.retries, RETRY_MAX_MS);
    this.retries += 1;
    this.hooks.retryInMs = delay;
    const due = performance.now() + delay;
    const tick = () => {
      const left = due - performance.now();
      if (left <= 0) {
        this.hooks.retryInMs = null;
        this.connect();
        return;
      }
      this.status.setConn("reconnecting", `reconnecting in ${Math.ceil(left / 1000)} s`);
      setTimeout(tick, Math.min(left, 250));
    };
    tick();
  }

  /** A retry that never opened: 403 means the token is refused (stop), else retry. */
  async _probeThenReconnect() {
    let code = null;
    try {
      code = (await fetch(this.url.replace(/^ws/, "http"), { cache: "no-store" })).status;
    } catch {
      code = null; // the gateway is down: keep trying
    }
    if (code === 403) {
      this.status.setConn("refused", "refused");
      this.status.showError("the gateway refuses this page's token (restarted with a new one?): open the URL it printed");
      return;
    }
    this._scheduleReconnect();
  }
}
