// The Web Worker that runs the viewer's connection (see stream_relay.js).
import { StreamRelay } from "./stream_relay.js";

const relay = new StreamRelay((message, transfer) => self.postMessage(message, transfer));
self.onmessage = (event) => relay.handle(event.data);
