// A Foxglove WebSocket viewer, independent of tpose: @foxglove/ws-protocol's client over `ws`.
// It subscribes to every advertised tpose session scene, decodes each message with the schema
// the server advertised (a protobuf FileDescriptorSet, through protobufjs) and prints one JSON
// line per event: {"subscribed": topic}, then {"topic", "log_time", "scene"} per message.
// Exits 0 after COUNT messages; 3 with {"refused": status} if the server refuses the upgrade.
//
//   node foxglove_viewer.cjs ws://127.0.0.1:8765 [TOKEN] [COUNT]
"use strict";
const WebSocket = require("ws");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, token, count] = process.argv.slice(2);
// A line too long for the pipe is written later: exit only once every line is out.
const emit = (v) => process.stdout.write(`${JSON.stringify(v)}\n`);
const exit = (code) => process.stdout.write("", () => process.exit(code));
const want = Number(count || 5);
const headers = token ? { Authorization: `Bearer ${token}` } : {};
// The Foxglove SDK's servers speak the ws-protocol spec as `foxglove.sdk.v1` (inline schemas);
// the client needs only a compatible subprotocol.
const ws = new WebSocket(url, ["foxglove.sdk.v1"], { headers });
ws.on("unexpected-response", (_req, res) => {
  emit({ refused: res.statusCode });
  exit(3);
});
const client = new FoxgloveClient({ ws });
const subscriptions = new Map();
let seen = 0;
client.on("advertise", (channels) => {
  for (const ch of channels) {
    if (!/^\/tpose\/sessions\/[0-9a-f]+\/scene$/.test(ch.topic)) continue;
    if (ch.encoding !== "protobuf" || ch.schemaEncoding !== "protobuf") {
      throw new Error(`unexpected encoding on ${ch.topic}: ${ch.encoding}/${ch.schemaEncoding}`);
    }
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(ch.schemaName);
    subscriptions.set(client.subscribe(ch.id), { topic: ch.topic, type });
    emit({ subscribed: ch.topic, schema: ch.schemaName });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sub = subscriptions.get(subscriptionId);
  if (!sub) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const scene = sub.type.toObject(sub.type.decode(bytes), { longs: Number, defaults: true });
  if (seen >= want) return;
  emit({ topic: sub.topic, log_time: String(timestamp), scene });
  seen += 1;
  if (seen >= want) {
    ws.close();
    exit(0);
  }
});
client.on("error", (e) => {
  console.error(String(e));
  exit(2);
});
