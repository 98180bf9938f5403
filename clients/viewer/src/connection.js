// The WebSocket connection to facerelayd (`GET /ws`): Hello/Welcome, requests matched to
// replies by request id, pushed envelopes handed on, reconnection with backoff.
import { StatusCode } from "./gen/facerelay_pb.js";
import { decodeEnvelope, frameAckEnvelope, helloEnvelope, requestEnvelope } from "./envelope.js";
import { backoffDelayMs } from "./backoff.js";

/** The daemon refuses more than 64 waiting requests per connection; so does this side. */
const MAX_PENDING_REQUESTS = 64;

export class Connection {
  /** `url`: ws://host/ws. `handlers`: onReady(welcome), onDown(reason, retryMs),
   *  onEnvelope(envelope, byteLength) for everything that is not a reply or the welcome,
   *  onError(message). */
  constructor(url, handlers, { clientName = "facerelay-viewer", WebSocketImpl = globalThis.WebSocket } = {}) {
    this.url = url;
    this.handlers = handlers;
    this.clientName = clientName;
    this.WebSocketImpl = WebSocketImpl;
    this.socket = null;
    this.isReady = false;
    this.attempt = 0;
    this.nextRequestId = 1;
    this.pending = new Map();
    this.timer = null;
    this.isStopped = false;
  }

  start() {
    this.isStopped = false;
    this.open();
  }

  stop() {
    this.isStopped = true;
    clearTimeout(this.timer);
    if (this.socket) this.socket.close();
  }

  /** Sends Request{command: value}; resolves with the Reply's result value on
   *  STATUS_CODE_OK, rejects with the Reply's message otherwise or when the connection
   *  goes away first. */
  request(command, value = {}) {
    if (!this.isReady) return Promise.reject(new Error(`${command}: not connected to facerelayd`));
    if (this.pending.size >= MAX_PENDING_REQUESTS) {
      return Promise.reject(new Error(`${command}: ${MAX_PENDING_REQUESTS} requests already wait for replies`));
    }
    const id = this.nextRequestId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { command, resolve, reject });
      this.socket.send(requestEnvelope(id, command, value));
    });
  }

  /** Acknowledges `frameCount` frames of rig `rigId` (a subscription with framesInFlight);
   *  nothing when not connected (a new connection starts with no frame outstanding). */
  acknowledge(rigId, frameCount = 1) {
    if (this.isReady) this.socket.send(frameAckEnvelope(rigId, frameCount));
  }

  open() {
    const socket = new this.WebSocketImpl(this.url);
    socket.binaryType = "arraybuffer";
    this.socket = socket;
    socket.onopen = () => socket.send(helloEnvelope(this.clientName));
    socket.onmessage = (event) => this.receive(event.data);
    socket.onclose = (event) => this.down(event.code === 1000 ? "closed" : `closed (code ${event.code})`);
    socket.onerror = () => {}; // always followed by close
  }

  receive(data) {
    if (typeof data === "string") {
      this.handlers.onError?.("facerelayd sent a text message; only binary Envelopes are expected");
      return;
    }
    let envelope;
    try {
      envelope = decodeEnvelope(data);
    } catch (error) {
      this.handlers.onError?.(error.message);
      return;
    }
    const { case: kind, value } = envelope.content;
    if (kind === "welcome") {
      this.isReady = true;
      this.attempt = 0;
      this.handlers.onReady?.(value);
    } else if (kind === "reply") {
      this.settle(value);
    } else {
      this.handlers.onEnvelope?.(envelope, data.byteLength);
    }
  }

  settle(reply) {
    const id = Number(reply.requestId);
    const waiting = this.pending.get(id);
    if (!waiting) {
      // request_id 0: the daemon refused the connection itself (version, token).
      this.handlers.onError?.(`facerelayd: ${reply.message || `status ${StatusCode[reply.status]}`}`);
      return;
    }
    this.pending.delete(id);
    if (reply.status === StatusCode.OK) {
      waiting.resolve(reply.result.value);
    } else {
      waiting.reject(new Error(`${waiting.command}: ${StatusCode[reply.status]}: ${reply.message}`));
    }
  }

  down(reason) {
    const wasReady = this.isReady;
    this.isReady = false;
    this.socket = null;
    for (const { command, reject } of this.pending.values()) {
      reject(new Error(`${command}: the connection to facerelayd was ${reason}`));
    }
    this.pending.clear();
    if (this.isStopped) return;
    const retryMs = backoffDelayMs(this.attempt++);
    this.handlers.onDown?.(wasReady ? `connection ${reason}` : "no answer", retryMs);
    this.timer = setTimeout(() => this.open(), retryMs);
  }
}
