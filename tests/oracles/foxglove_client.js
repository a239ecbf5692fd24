// Foxglove's own WebSocket client (@foxglove/ws-protocol, with the `ws` package under it)
// against pushswarm's live view: connects with its default subprotocol
// (foxglove.websocket.v1), subscribes to the topics named on the command line as they
// are advertised, and prints one JSON line per topic with its first message, then
// exits; or exits 1 after the timeout with what it got.
//
// usage: node foxglove_client.js ws://127.0.0.1:8765 TIMEOUT_S /topic [/topic ...]
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, timeoutS, ...wanted] = process.argv.slice(2);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const topicOf = new Map();
const got = new Map();
const done = (code) => {
  console.log(JSON.stringify({ protocol: ws.protocol, got: [...got.keys()] }));
  process.exit(code);
};
client.on("error", (e) => console.error("client error:", e.message));
client.on("advertise", (channels) => {
  for (const c of channels) {
    if (wanted.includes(c.topic)) {
      const sub = client.subscribe(c.id);
      topicOf.set(sub, c.topic);
    }
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const topic = topicOf.get(subscriptionId);
  if (topic === undefined || got.has(topic)) return;
  const text = new TextDecoder().decode(data);
  got.set(topic, text);
  console.log(JSON.stringify({ topic, message: JSON.parse(text) }));
  if (wanted.every((t) => got.has(t))) done(0);
});
setTimeout(() => done(1), Number(timeoutS) * 1000);
