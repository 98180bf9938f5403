// One WebSocket message = one serialized facerelay.v1.Envelope (no varint prefix: the
// WebSocket frames messages itself). Encoding and decoding go through the code that
// protoc-gen-es generates from proto/facerelay.proto at build time.
import { create, fromBinary, toBinary } from "@bufbuild/protobuf";
import { EnvelopeSchema } from "./gen/facerelay_pb.js";

/** The protocol version this viewer speaks (Hello.protocol_version). */
export const PROTOCOL_VERSION = 1;

/** Serializes an Envelope given as a protobuf-es init object, e.g.
 *  `{ content: { case: "hello", value: { protocolVersion: 1 } } }`. */
export function encodeEnvelope(init) {
  return toBinary(EnvelopeSchema, create(EnvelopeSchema, init));
}

/** Parses one binary WebSocket message (ArrayBuffer or Uint8Array) into an Envelope.
 *  Throws an Error naming the size when the bytes are not an Envelope. */
export function decodeEnvelope(data) {
  const bytes = data instanceof Uint8Array ? data : new Uint8Array(data);
  try {
    return fromBinary(EnvelopeSchema, bytes);
  } catch (error) {
    throw new Error(`decodeEnvelope: ${bytes.byteLength} bytes are not a facerelay.v1.Envelope (${error.message})`);
  }
}

/** The Hello that opens a connection. */
export function helloEnvelope(clientName) {
  return encodeEnvelope({
    content: { case: "hello", value: { protocolVersion: PROTOCOL_VERSION, clientName } },
  });
}

/** A Request envelope: `command` is the oneof case ("listRigs", "getRigMesh",
 *  "subscribe", ...), `value` its message init. */
export function requestEnvelope(requestId, command, value = {}) {
  return encodeEnvelope({
    content: {
      case: "request",
      value: { requestId: BigInt(requestId), command: { case: command, value } },
    },
  });
}

/** A FrameAck: `frameCount` frames of rig `rigId` consumed (flow control). */
export function frameAckEnvelope(rigId, frameCount = 1) {
  return encodeEnvelope({ content: { case: "frameAck", value: { rigId, frameCount } } });
}
