import { describe, expect, it } from "vitest";
import { StreamRelay } from "../../src/stream_relay.js";
import { WorkerConnection } from "../../src/worker_connection.js";
import { decodeEnvelope, encodeEnvelope } from "../../src/envelope.js";
import { StatusCode } from "../../src/gen/facerelay_pb.js";

/** A WebSocket stand-in: records what is sent; the test plays the daemon. */
class FakeSocket {
  static last = null;
  constructor(url) { this.url = url; this.sent = []; FakeSocket.last = this; }
  send(bytes) { this.sent.push(decodeEnvelope(bytes)); }
  close() { this.onclose?.({ code: 1006 }); }
  deliver(init) {
    const bytes = encodeEnvelope(init);
    this.onmessage({ data: bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength) });
  }
  sentOf(kind) { return this.sent.filter((e) => e.content.case === kind).map((e) => e.content.value); }
}

const welcome = { content: { case: "welcome", value: { serverName: "test", protocolVersion: 1 } } };
const frame = (rigId, sequence, bytes) => ({
  content: { case: "vertexFrame", value: { rigId, sequence: BigInt(sequence), vertexCount: 1, payload: new Uint8Array(bytes).fill(7) } },
});

/** A relay on a fake socket, connected, and the messages it posted to the page. */
function connectedRelay(options = {}) {
  const posted = [];
  let clock = 1000;
  const relay = new StreamRelay((message, transfer) => posted.push({ message, transfer }),
    { WebSocketImpl: FakeSocket, now: () => ++clock, ...options });
  relay.handle({ kind: "start", url: "ws://127.0.0.1:1/ws" });
  const socket = FakeSocket.last;
  socket.onopen();
  socket.deliver(welcome);
  return { relay, socket, posted };
}

const flush = () => new Promise((resolve) => setTimeout(resolve, 0));

describe("the worker's stream relay", () => {
  it("says hello, reports the welcome and routes a reply to the page's request id", async () => {
    const { relay, socket, posted } = connectedRelay();
    expect(socket.sentOf("hello")).toHaveLength(1);
    expect(posted[0].message).toMatchObject({ kind: "ready", welcome: { serverName: "test" } });
    relay.handle({ kind: "request", id: 41, command: "listRigs", value: {} });
    const [request] = socket.sent.filter((e) => e.content.case === "request").map((e) => e.content.value);
    expect(request.command.case).toBe("listRigs");
    socket.deliver({ content: { case: "reply", value: { requestId: request.requestId, status: StatusCode.OK,
      result: { case: "listRigs", value: { rigs: [{ rigId: 3, name: "a" }] } } } } });
    await flush();
    const reply = posted.find((p) => p.message.kind === "reply").message;
    expect(reply.id).toBe(41);
    expect(reply.result.rigs[0].name).toBe("a");
    // a refusal comes back as the error text
    relay.handle({ kind: "request", id: 42, command: "getRigMesh", value: { rigId: 9 } });
    const second = socket.sentOf("request")[1];
    socket.deliver({ content: { case: "reply", value: { requestId: second.requestId, status: StatusCode.NOT_FOUND, message: "no rig 9" } } });
    await flush();
    expect(posted.filter((p) => p.message.kind === "reply")[1].message).toMatchObject({ id: 42 });
    expect(posted.filter((p) => p.message.kind === "reply")[1].message.error).toMatch(/NOT_FOUND: no rig 9/);
  });

  it("acknowledges each vertex frame at once when the subscription is flow-controlled, and stamps its arrival", async () => {
    const { relay, socket, posted } = connectedRelay();
    socket.deliver(frame(3, 1, 12));
    expect(socket.sentOf("frameAck")).toHaveLength(0); // not subscribed with frames_in_flight
    relay.handle({ kind: "request", id: 1, command: "subscribe", value: { rigIds: [3], framesInFlight: 2 } });
    socket.deliver(frame(3, 2, 12));
    socket.deliver(frame(4, 1, 12));
    expect(socket.sentOf("frameAck").map((a) => a.rigId)).toEqual([3, 4]);
    const frames = posted.filter((p) => p.message.kind === "envelope").map((p) => p.message);
    expect(frames).toHaveLength(3);
    expect(frames[1].arrivalMs).toBeGreaterThan(frames[0].arrivalMs);
    expect(frames[1].envelope.content.value.sequence).toBe(2n);
    // the payload's buffer is moved to the page, not copied
    const moved = posted.filter((p) => p.message.kind === "envelope")[1];
    expect(moved.transfer).toEqual([moved.message.envelope.content.value.payload.buffer]);
    relay.handle({ kind: "request", id: 2, command: "subscribe", value: { rigIds: [3] } });
    socket.deliver(frame(3, 3, 12));
    expect(socket.sentOf("frameAck")).toHaveLength(2);
  });

  it("hands the page at most maxBytesInPage of payloads it has not taken; the rest arrive counted, without payload", () => {
    const { relay, socket, posted } = connectedRelay({ maxBytesInPage: 1000 });
    for (let s = 1; s <= 3; ++s) socket.deliver(frame(3, s, 400));
    let frames = posted.filter((p) => p.message.kind === "envelope").map((p) => p.message);
    expect(frames.map((f) => f.isPayloadDropped)).toEqual([false, false, true]);
    expect(frames[2].envelope.content.value.payload.byteLength).toBe(0);
    expect(frames[2].envelope.content.value.sequence).toBe(3n);
    relay.handle({ kind: "consumed", bytes: 800 }); // the page took both
    socket.deliver(frame(3, 4, 400));
    frames = posted.filter((p) => p.message.kind === "envelope").map((p) => p.message);
    expect(frames[3].isPayloadDropped).toBe(false);
    expect(frames[3].envelope.content.value.payload.byteLength).toBe(400);
  });

  it("reports the connection going away, fails the requests waiting, and starts anew on reconnection", async () => {
    const { relay, socket, posted } = connectedRelay({ maxBytesInPage: 500 });
    socket.deliver(frame(3, 1, 400));
    relay.handle({ kind: "request", id: 5, command: "listRigs", value: {} });
    socket.close();
    await flush();
    expect(posted.find((p) => p.message.kind === "down").message.retryMs).toBeGreaterThan(0);
    expect(posted.find((p) => p.message.kind === "reply").message).toMatchObject({ id: 5 });
    expect(posted.find((p) => p.message.kind === "reply").message.error).toMatch(/connection/);
    clearTimeout(relay.connection.timer);
    relay.connection.open();
    const again = FakeSocket.last;
    again.onopen();
    again.deliver(welcome);
    again.deliver(frame(3, 2, 400)); // nothing counts as untaken from before
    expect(posted.filter((p) => p.message.kind === "envelope").at(-1).message.isPayloadDropped).toBe(false);
    relay.connection.stop();
  });
});

describe("the page's side of the worker connection", () => {
  /** A worker stand-in: what the page posts, and a way to answer as the relay would. */
  function fakeWorker() {
    return { posted: [], postMessage(m) { this.posted.push(m); }, answer(m) { this.onmessage({ data: m }); } };
  }

  it("resolves and rejects requests by id, refuses them before the connection is ready, and reports taken payloads", async () => {
    const worker = fakeWorker();
    const seen = [];
    const connection = new WorkerConnection("ws://h/ws", {
      onReady: (w) => seen.push(["ready", w.serverName]),
      onDown: (reason) => seen.push(["down", reason]),
      onEnvelope: (e, bytes, arrivalMs, isPayloadDropped) => seen.push(["envelope", e.content.case, bytes, arrivalMs, isPayloadDropped]),
      onError: (m) => seen.push(["error", m]),
    }, worker);
    await expect(connection.request("listRigs")).rejects.toThrow(/not connected/);
    connection.start();
    expect(worker.posted[0]).toEqual({ kind: "start", url: "ws://h/ws" });
    worker.answer({ kind: "ready", welcome: { serverName: "d" } });
    const listed = connection.request("listRigs", {});
    const failed = connection.request("getRigMesh", { rigId: 2 });
    const [a, b] = worker.posted.filter((m) => m.kind === "request");
    expect(a).toMatchObject({ command: "listRigs" });
    worker.answer({ kind: "reply", id: b.id, error: "getRigMesh: NOT_FOUND: no rig 2" });
    worker.answer({ kind: "reply", id: a.id, result: { rigs: [] } });
    await expect(listed).resolves.toEqual({ rigs: [] });
    await expect(failed).rejects.toThrow(/no rig 2/);
    worker.answer({ kind: "envelope", envelope: frame(3, 1, 300), byteLength: 320, arrivalMs: 5, isPayloadDropped: false });
    worker.answer({ kind: "envelope", envelope: { content: { case: "markerFrame", value: {} } }, byteLength: 40, arrivalMs: 6, isPayloadDropped: false });
    expect(worker.posted.filter((m) => m.kind === "consumed")).toEqual([{ kind: "consumed", bytes: 300 }]);
    worker.answer({ kind: "down", reason: "connection closed", retryMs: 250 });
    expect(connection.isReady).toBe(false);
    expect(seen).toEqual([["ready", "d"], ["envelope", "vertexFrame", 320, 5, false], ["envelope", "markerFrame", 40, 6, false], ["down", "connection closed"]]);
  });
});
