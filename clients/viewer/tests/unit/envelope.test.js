import { describe, expect, it } from "vitest";
import { decodeEnvelope, encodeEnvelope, frameAckEnvelope, helloEnvelope, requestEnvelope } from "../../src/envelope.js";
import { VertexEncoding } from "../../src/gen/facerelay_pb.js";

describe("envelopes", () => {
  it("round-trips a vertex frame with 64-bit stamps and bytes", () => {
    const payload = new Uint8Array([1, 2, 3, 4, 5, 6]);
    const bytes = encodeEnvelope({
      content: {
        case: "vertexFrame",
        value: { rigId: 7, sequence: 2n ** 40n + 3n, captureTimeNs: 1_766_000_000_123_456_789n, vertexCount: 1,
          encoding: VertexEncoding.DELTA_INT16, scale: 0.25, payload,
          headPose: { rotation: { w: 1 }, translation: { x: 0.5, y: 0, z: -2 } },
          timecode: { hours: 1, minutes: 2, seconds: 3, frames: 4, frameRate: 60 } },
      },
    });
    const back = decodeEnvelope(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
    expect(back.content.case).toBe("vertexFrame");
    const f = back.content.value;
    expect(f.rigId).toBe(7);
    expect(f.sequence).toBe(2n ** 40n + 3n);
    expect(f.captureTimeNs).toBe(1_766_000_000_123_456_789n);
    expect(f.scale).toBe(0.25);
    expect(Array.from(f.payload)).toEqual([1, 2, 3, 4, 5, 6]);
    expect(f.headPose.translation.z).toBe(-2);
    expect(f.timecode.frames).toBe(4);
  });
  it("encodes Hello and requests with their ids and commands", () => {
    const hello = decodeEnvelope(helloEnvelope("viewer-test"));
    expect(hello.content.case).toBe("hello");
    expect(hello.content.value.protocolVersion).toBe(1);
    expect(hello.content.value.clientName).toBe("viewer-test");
    const request = decodeEnvelope(requestEnvelope(42, "subscribe", { rigIds: [1, 2], markerSourceIds: [9] })).content.value;
    expect(request.requestId).toBe(42n);
    expect(request.command.case).toBe("subscribe");
    expect(request.command.value.rigIds).toEqual([1, 2]);
    expect(request.command.value.markerSourceIds).toEqual([9]);
  });
  it("encodes a flow-controlled subscribe and the frame acknowledgement", () => {
    const request = decodeEnvelope(requestEnvelope(7, "subscribe", { rigIds: [3], framesInFlight: 2 })).content.value;
    expect(request.command.value.framesInFlight).toBe(2);
    // Envelope field 8 (frame_ack, length-delimited), FrameAck{rig_id 3, frame_count 1}.
    const ack = frameAckEnvelope(3);
    expect(Array.from(ack)).toEqual([0x42, 4, 0x08, 3, 0x10, 1]);
    const back = decodeEnvelope(ack).content;
    expect(back.case).toBe("frameAck");
    expect(back.value.rigId).toBe(3);
    expect(back.value.frameCount).toBe(1);
  });
  it("says what it got when the bytes are no envelope", () => {
    expect(() => decodeEnvelope(new Uint8Array([0xff, 0xff, 0xff]))).toThrow(/3 bytes are not a facerelay.v1.Envelope/);
  });
});
