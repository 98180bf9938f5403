// An independent check of the WebSocket transport: Node's own WebSocket client (undici,
// `node --experimental-websocket` in Node 20) against a facerelayd it starts on ephemeral
// loopback ports. Hello, then ListRigs, each envelope encoded and decoded by hand from
// proto/facerelay.proto's field numbers; then a text message, which the daemon must
// count (websocket_text in /metrics) and answer by closing.
// Usage: node --experimental-websocket websocket_node_test.mjs <facerelayd>
// Exit 0 passed, 1 failed, 77 skipped (no global WebSocket in this Node).

import { spawn } from 'node:child_process';

if (typeof WebSocket === 'undefined') {
  console.log('no global WebSocket in this Node: skipped');
  process.exit(77);
}

const fail = (message) => {
  console.error(`FAILED: ${message}`);
  process.exitCode = 1;
};

// --- protobuf by hand: varints, tags, length-delimited fields
const varint = (n) => {
  const out = [];
  let v = BigInt(n);
  do {
    let byte = Number(v & 0x7fn);
    v >>= 7n;
    if (v > 0n) byte |= 0x80;
    out.push(byte);
  } while (v > 0n);
  return out;
};
const field = (number, bytes) => [...varint((number << 3) | 2), ...varint(bytes.length), ...bytes];
const varintField = (number, n) => [...varint(number << 3), ...varint(n)];
const utf8 = (s) => [...new TextEncoder().encode(s)];

// The fields of a message: [{number, value}] with value a BigInt or a Uint8Array.
const parse = (bytes) => {
  const fields = [];
  let i = 0;
  const readVarint = () => {
    let result = 0n;
    let shift = 0n;
    for (;;) {
      if (i >= bytes.length) throw new Error('truncated varint');
      const b = bytes[i++];
      result |= BigInt(b & 0x7f) << shift;
      shift += 7n;
      if ((b & 0x80) === 0) return result;
    }
  };
  while (i < bytes.length) {
    const tag = Number(readVarint());
    const number = tag >> 3;
    const type = tag & 7;
    if (type === 0) fields.push({ number, value: readVarint() });
    else if (type === 2) {
      const length = Number(readVarint());
      fields.push({ number, value: bytes.subarray(i, i + length) });
      i += length;
    } else if (type === 1) i += 8;
    else if (type === 5) i += 4;
    else throw new Error(`wire type ${type}`);
  }
  return fields;
};
const get = (fields, number) => fields.find((f) => f.number === number)?.value;

// Envelope.hello = 1 { protocol_version = 1, client_name = 2 }
const hello = field(1, [...varintField(1, 1), ...field(2, utf8('node-websocket-test'))]);
// Envelope.request = 2 { request_id = 1, list_rigs = 4 {} }
const listRigs = field(2, [...varintField(1, 1), ...field(4, [])]);

// --- the daemon
const daemon = spawn(process.argv[2], ['--udp-port', '0', '--tcp-port', '0', '--metrics-port',
  '0', '--worker-threads', '1', '--log-level', 'warning'], { stdio: ['ignore', 'pipe', 'inherit'] });
const timeout = setTimeout(() => {
  fail('no result within 30 s');
  daemon.kill('SIGTERM');
  process.exit(1);
}, 30000);

const port = await new Promise((resolve, reject) => {
  let out = '';
  daemon.stdout.on('data', (chunk) => {
    out += chunk;
    const match = /metrics=(\d+)/.exec(out);
    if (match) resolve(Number(match[1]));
  });
  daemon.on('exit', (code) => reject(new Error(`facerelayd exited with ${code}`)));
});

const open = (url) => new Promise((resolve, reject) => {
  const ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  const messages = [];
  const waiting = [];
  ws.onmessage = (event) => {
    const bytes = new Uint8Array(event.data);
    if (waiting.length) waiting.shift()(bytes);
    else messages.push(bytes);
  };
  ws.next = () => new Promise((r) => (messages.length ? r(messages.shift()) : waiting.push(r)));
  ws.closed = new Promise((r) => ws.addEventListener('close', r));
  ws.onopen = () => resolve(ws);
  ws.onerror = (e) => reject(new Error(`WebSocket error: ${e.message ?? e.type}`));
});

try {
  const ws = await open(`ws://127.0.0.1:${port}/ws`);
  ws.send(new Uint8Array(hello));
  const welcome = get(parse(await ws.next()), 5);
  if (!welcome) fail('the first message is no Welcome');
  else if (get(parse(welcome), 1) !== 1n) fail('Welcome.protocol_version is not 1');
  else if (new TextDecoder().decode(get(parse(welcome), 2)) !== 'facerelayd') fail('server_name');

  ws.send(new Uint8Array(listRigs));
  const reply = get(parse(await ws.next()), 6);
  if (!reply) fail('no Reply to ListRigs');
  else {
    const r = parse(reply);
    if (get(r, 1) !== 1n) fail(`Reply.request_id ${get(r, 1)}, not 1`);
    if (get(r, 2) !== 1n) fail(`Reply.status ${get(r, 2)}, not STATUS_CODE_OK`);
    const result = get(r, 5);
    if (!result) fail('Reply without list_rigs');
    else if (parse(result).length !== 0) fail('rigs listed by a daemon that has none');
  }
  ws.close();

  const text = await open(`ws://127.0.0.1:${port}/ws`);
  text.send('{"hello": {}}');
  await text.closed;
  const metrics = await (await fetch(`http://127.0.0.1:${port}/metrics`)).text();
  if (!metrics.includes('facerelay_drops_total{reason="websocket_text"} 1')) {
    fail('the text message is not counted as websocket_text');
  }
  if (process.exitCode !== 1) console.log('passed: Hello, ListRigs and a refused text message over /ws');
} catch (error) {
  fail(error.message);
} finally {
  clearTimeout(timeout);
  daemon.kill('SIGTERM');
}
