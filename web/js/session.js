// One shared session over its WebSocket (README "Shared sessions"): edits
// go out as JSON with a "ref"; the server answers the editor with "ack" or
// "error" and pushes every participant a "state" (JSON) followed by its pose
// frame (binary). Events: 'state' {state, frame}, 'participants', 'status'.
import { parsePoseReply } from './pose_frame.js';

export class SessionClient extends EventTarget {
  // mesh: what pose frames carry, 'weights' (the morph basis's) or 'stream'.
  constructor(sessionId, name, mesh = 'stream') {
    super();
    this.mesh = mesh;
    this.id = sessionId;
    this.name = name;
    this.nextRef = 1;
    this.pending = new Map(); // ref -> {resolve, reject}
    this.awaitingFrame = null; // the state JSON whose pose frame comes next
    this.you = null;
    this.retryMs = 500;
    this.closed = false;
  }

  connect() {
    const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const url = `${scheme}//${location.host}/v1/sessions/${encodeURIComponent(this.id)}/ws?name=${encodeURIComponent(this.name)}&mesh=${this.mesh}`;
    const ws = new WebSocket(url);
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => { this.retryMs = 500; this.emit('status', { online: true }); };
    ws.onmessage = (ev) => this.onMessage(ev.data);
    ws.onclose = (ev) => {
      for (const p of this.pending.values()) p.reject(new Error('connection closed'));
      this.pending.clear();
      this.awaitingFrame = null;
      const gone = ev.code === 4000; // the session was deleted
      this.emit('status', { online: false, code: ev.code, reason: ev.reason, gone });
      if (!this.closed && !gone) {
        setTimeout(() => this.connect(), this.retryMs);
        this.retryMs = Math.min(this.retryMs * 2, 8000);
      }
    };
  }

  close() { this.closed = true; if (this.ws) this.ws.close(1000); }

  emit(type, detail) { this.dispatchEvent(new CustomEvent(type, { detail })); }

  onMessage(data) {
    if (typeof data !== 'string') {
      const state = this.awaitingFrame;
      this.awaitingFrame = null;
      let frame;
      try {
        frame = parsePoseReply(data);
      } catch (e) {
        this.emit('problem', { title: 'Bad pose frame from the server', detail: e.message });
        return;
      }
      if (state) this.emit('state', { state, frame });
      return;
    }
    let msg;
    try {
      msg = JSON.parse(data);
    } catch {
      this.emit('problem', { title: 'Bad message from the server', detail: data.slice(0, 80) });
      return;
    }
    switch (msg.type) {
      case 'welcome':
        this.you = msg.you;
        this.emit('participants', { participants: msg.participants, you: this.you });
        this.awaitingFrame = msg;
        break;
      case 'state':
        this.awaitingFrame = msg;
        break;
      case 'participants':
        this.emit('participants', { participants: msg.participants, you: this.you });
        break;
      case 'ack':
      case 'error': {
        const p = this.pending.get(msg.ref);
        this.pending.delete(msg.ref);
        if (msg.type === 'ack') {
          if (p) p.resolve(msg);
        } else {
          const err = Object.assign(new Error(msg.detail || msg.error), { status: msg.status, error: msg.error });
          if (p) p.reject(err);
          else this.emit('problem', { title: msg.error, detail: msg.detail });
        }
        break;
      }
      default:
        break; // a newer server's message: ignore
    }
  }

  // Send one edit; resolves with its ack, rejects with the server's error.
  edit(msg) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN)
      return Promise.reject(new Error('not connected to the server'));
    const ref = this.nextRef++;
    this.ws.send(JSON.stringify({ ...msg, ref }));
    return new Promise((resolve, reject) => this.pending.set(ref, { resolve, reject }));
  }
}
