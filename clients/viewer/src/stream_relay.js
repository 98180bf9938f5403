// The viewer's connection, run in a Web Worker (stream_worker.js): the WebSocket, the
// protobuf decoding, the frame acknowledgements and the arrival stamps live off the page's
// main thread. The main thread waits for software GL to finish each picture (100 ms and
// more per frame for two full heads in headless Chromium), and while it waits it reads no
// WebSocket message: on the main thread, a 30 Hz stream arrived at 10 frames/s and the
// acknowledgements of flow control waited with it. Here frames are received, stamped and
// acknowledged as they come, and handed to the page, which draws the newest.
//
// Messages from the page: { kind: "start", url }, { kind: "request", id, command, value },
// { kind: "consumed", bytes } (the payload bytes of vertex frames the page has taken).
// Messages to the page: { kind: "ready", welcome }, { kind: "down", reason, retryMs },
// { kind: "error", message }, { kind: "reply", id, result } or { kind: "reply", id, error },
// { kind: "envelope", envelope, byteLength, arrivalMs, isPayloadDropped }: every envelope,
// stamped with its arrival (Date.now()); a vertex frame arriving while the page has not
// taken MAX_BYTES_IN_PAGE bytes of payloads comes without its payload (isPayloadDropped),
// so that the page still counts it, and it is not drawn.
import { Connection } from "./connection.js";

/** Payload bytes handed to the page and not yet taken, at most (the page takes them
 *  between pictures: 4 full-head rigs at 120 Hz are 154 MB/s in float32, 77 in int16). */
export const MAX_BYTES_IN_PAGE = 32 * 1024 * 1024;

export class StreamRelay {
  /** `post(message, transfer)`: to the page. */
  constructor(post, { WebSocketImpl = globalThis.WebSocket, maxBytesInPage = MAX_BYTES_IN_PAGE, now = () => Date.now() } = {}) {
    this.post = post;
    this.WebSocketImpl = WebSocketImpl;
    this.maxBytesInPage = maxBytesInPage;
    this.now = now;
    this.connection = null;
    this.bytesInPage = 0;
    this.isFlowControlled = false; // the last subscribe asked for frames_in_flight
  }

  handle(message) {
    switch (message.kind) {
      case "start": return this.start(message.url);
      case "request": return this.request(message.id, message.command, message.value);
      case "consumed": this.bytesInPage = Math.max(0, this.bytesInPage - message.bytes); return undefined;
      default: this.post({ kind: "error", message: `viewer worker: unknown message kind '${message.kind}'` });
    }
    return undefined;
  }

  start(url) {
    this.connection = new Connection(url, {
      onReady: (welcome) => this.post({ kind: "ready", welcome }),
      onDown: (reason, retryMs) => {
        this.isFlowControlled = false;
        this.bytesInPage = 0;
        this.post({ kind: "down", reason, retryMs });
      },
      onEnvelope: (envelope, byteLength) => this.receive(envelope, byteLength),
      onError: (message) => this.post({ kind: "error", message }),
    }, { WebSocketImpl: this.WebSocketImpl });
    this.connection.start();
  }

  async request(id, command, value) {
    if (command === "subscribe") this.isFlowControlled = (value.framesInFlight ?? 0) > 0;
    try {
      const result = await this.connection.request(command, value);
      this.post({ kind: "reply", id, result });
    } catch (error) {
      this.post({ kind: "reply", id, error: error.message });
    }
  }

  receive(envelope, byteLength) {
    const arrivalMs = this.now();
    const { case: kind, value } = envelope.content;
    if (kind !== "vertexFrame") {
      this.post({ kind: "envelope", envelope, byteLength, arrivalMs, isPayloadDropped: false });
      return;
    }
    // Received: the daemon may send the next (frames of a rig no longer shown too).
    if (this.isFlowControlled) this.connection.acknowledge(value.rigId);
    const bytes = value.payload.byteLength;
    if (this.bytesInPage + bytes > this.maxBytesInPage) {
      value.payload = new Uint8Array(0);
      this.post({ kind: "envelope", envelope, byteLength, arrivalMs, isPayloadDropped: true });
      return;
    }
    this.bytesInPage += bytes;
    // The payload is a view of the message's buffer, which nothing here keeps: moved, not copied.
    this.post({ kind: "envelope", envelope, byteLength, arrivalMs, isPayloadDropped: false }, [value.payload.buffer]);
  }
}
