// Connects to a Foxglove WebSocket endpoint (offering foxglove.sdk.v1: the foxglove crate's
// server refuses the older foxglove.websocket.v1 this package names), subscribes to a point cloud and
// an authority state, decodes both with the schemas the server advertised (protobuf
// FileDescriptorSets) and prints them as one JSON line. Usage: node client.mjs URL ROBOT
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

const { FoxgloveClient } = wsProtocol;
const [url, robot] = process.argv.slice(2);
const wanted = {
  [`/spirit/${robot}/sensor/points`]: "cloud",
  [`/spirit/${robot}/authority/state`]: "authority",
  [`/spirit/${robot}/scene`]: "scene",
};
const client = new FoxgloveClient({ ws: new WebSocket(url, ["foxglove.sdk.v1"]) });
const subscriptions = new Map();
const out = {};
const timer = setTimeout(() => { console.error(`timeout; got ${Object.keys(out)}`); process.exit(2); }, 30000);

client.on("error", (e) => { console.error(`error: ${e}`); process.exit(3); });
client.on("advertise", (channels) => {
  for (const ch of channels) {
    const name = wanted[ch.topic];
    if (!name || ch.encoding !== "protobuf") continue;
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(ch.schemaName);
    subscriptions.set(client.subscribe(ch.id), { name, type, schema: ch.schemaName });
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const sub = subscriptions.get(subscriptionId);
  if (!sub || out[sub.name]) return;
  const m = sub.type.toObject(sub.type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength)),
    { longs: Number, bytes: Array, defaults: true });
  if (sub.name === "cloud") {
    out.cloud = { schema: sub.schema, points: m.data.length / (m.point_stride ?? m.pointStride), fields: m.fields.map((f) => f.name), frameId: m.frame_id ?? m.frameId };
  } else if (sub.name === "authority") {
    out.authority = { schema: sub.schema, alpha: m.alpha, beta: m.beta, reason: m.reason, mode: m.mode };
  } else {
    out.scene = { schema: sub.schema, spheres: m.entities.reduce((n, e) => n + e.spheres.length, 0) };
  }
  if (out.cloud && out.authority) {
    clearTimeout(timer);
    console.log(JSON.stringify(out));
    client.close();
    process.exit(0);
  }
});
