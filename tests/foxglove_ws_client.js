// An independent client of `axebot up --foxglove`: Foxglove's own JavaScript client
// (@foxglove/ws-protocol) over the `ws` package, decoding protobuf with protobufjs from
// the schema the server advertises, as Foxglove does. Used by tests/test_foxglove.py.
//
//   node foxglove_ws_client.js ws://127.0.0.1:PORT TOPIC
//
// Prints one JSON object a line: {"event":"advertise","channels":[...]} for every
// advertisement, {"event":"pose","t_ns":"...","x":...,"y":...} for every PoseInFrame on
// TOPIC. Ends when its standard input closes (the test's end) or the server goes away.
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, topic] = process.argv.slice(2);
const say = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");

// the client's own subprotocol, "foxglove.websocket.v1", as a user of the package offers it:
// axebot's front (axebot/foxglove_front.py) hands it to foxglove-sdk's server as "foxglove.sdk.v1",
// the same protocol under its new name
const client = new FoxgloveClient({ ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]) });
const decoders = new Map();

client.on("advertise", (channels) => {
  say({ event: "advertise", channels: channels.map((c) => ({
    topic: c.topic, schemaName: c.schemaName, encoding: c.encoding, schemaEncoding: c.schemaEncoding })) });
  for (const channel of channels) {
    if (channel.topic !== topic) continue;
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(channel.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
    decoders.set(client.subscribe(channel.id), type);
  }
});

client.on("message", ({ subscriptionId, timestamp, data }) => {
  const type = decoders.get(subscriptionId);
  if (type === undefined) return;
  const msg = type.toObject(type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength)),
                            { defaults: true });
  // fromDescriptor keeps the descriptor's field names (frame_id), a .proto parse would camelCase them
  say({ event: "pose", t_ns: timestamp.toString(), frame_id: msg.frame_id ?? msg.frameId,
        x: msg.pose.position.x, y: msg.pose.position.y });
});

client.on("error", (err) => say({ event: "error", message: String(err && err.message || err) }));
client.on("close", () => { say({ event: "close" }); process.exit(0); });
process.stdin.on("end", () => { client.close(); process.exit(0); });
process.stdin.resume();
