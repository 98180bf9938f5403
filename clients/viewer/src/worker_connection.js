// The page's side of the connection run in a Web Worker (stream_relay.js): the same
// handlers and request() as Connection, with each pushed envelope's arrival time as the
// worker stamped it.

export class WorkerConnection {
  /** `url`: ws://host/ws. `handlers`: onReady(welcome), onDown(reason, retryMs),
   *  onEnvelope(envelope, byteLength, arrivalMs, isPayloadDropped), onError(message).
   *  `worker`: a Worker running stream_worker.js (or anything with postMessage and
   *  onmessage, for tests). */
  constructor(url, handlers, worker) {
    this.url = url;
    this.handlers = handlers;
    this.worker = worker;
    this.isReady = false;
    this.nextRequestId = 1;
    this.pending = new Map();
    worker.onmessage = (event) => this.receive(event.data);
    worker.onerror = (event) => handlers.onError?.(`viewer worker: ${event.message ?? "failed"}`);
  }

  start() {
    this.worker.postMessage({ kind: "start", url: this.url });
  }

  /** Sends Request{command: value}; resolves with the Reply's result value, rejects with
   *  its message (or when the connection goes away first). The worker's Connection bounds
   *  the requests waiting, and answers every one. */
  request(command, value = {}) {
    if (!this.isReady) return Promise.reject(new Error(`${command}: not connected to facerelayd`));
    const id = this.nextRequestId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      this.worker.postMessage({ kind: "request", id, command, value });
    });
  }

  receive(message) {
    switch (message.kind) {
      case "ready":
        this.isReady = true;
        this.handlers.onReady?.(message.welcome);
        break;
      case "down":
        this.isReady = false;
        this.handlers.onDown?.(message.reason, message.retryMs);
        break;
      case "error":
        this.handlers.onError?.(message.message);
        break;
      case "reply": {
        const waiting = this.pending.get(message.id);
        if (!waiting) break;
        this.pending.delete(message.id);
        if (message.error !== undefined) waiting.reject(new Error(message.error));
        else waiting.resolve(message.result);
        break;
      }
      case "envelope":
        if (message.envelope.content.case === "vertexFrame") {
          this.worker.postMessage({ kind: "consumed", bytes: message.envelope.content.value.payload.byteLength });
        }
        this.handlers.onEnvelope?.(message.envelope, message.byteLength, message.arrivalMs, message.isPayloadDropped);
        break;
      default:
        this.handlers.onError?.(`viewer worker: unknown message kind '${message.kind}'`);
    }
  }
}
