// A Foxglove WebSocket viewer for the tests and the benchmark: connects as the Foxglove app does
// (FoxgloveClient over the foxglove.sdk.v1 subprotocol), subscribes to every channel it is offered,
// parses each ros2msg schema with @foxglove/rosmsg and decodes each CDR message with
// @foxglove/rosmsg2-serialization. One JSON object per line on stdout:
//   {"op":"serverInfo", ...} {"op":"advertise","channel":{...}} {"op":"unadvertise","topic":...}
//   {"op":"message","topic":...,"logTime":"ns","size":n,"data":{...}} {"op":"time","time":"ns"}
// Usage: node viewer.mjs URL [--no-decode] [--retry S]
//   --no-decode: count messages, decode and print none; --retry S: until S seconds have passed, connect
//   again 50 ms after a refused connection (a server that is still starting)
import wsProtocol from "@foxglove/ws-protocol";
import rosmsg from "@foxglove/rosmsg";
import serialization from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const { parse } = rosmsg;
const { MessageReader } = serialization;

const url = process.argv[2];
const decode = !process.argv.includes("--no-decode");
const retryIndex = process.argv.indexOf("--retry");
const retryUntil = Date.now() + (retryIndex > 0 ? 1000 * Number(process.argv[retryIndex + 1]) : 0);
if (!url) {
  console.error("usage: node viewer.mjs ws://HOST:PORT [--no-decode]");
  process.exit(2);
}

// JSON for decoded values: 64-bit integers as decimal strings, non-finite floats as strings,
// typed arrays (float64[36] covariances, uint8[]) as plain arrays
function jsonValue(_key, value) {
  if (typeof value === "bigint") return value.toString();
  if (typeof value === "number" && !Number.isFinite(value)) return String(value);
  if (ArrayBuffer.isView(value)) return Array.from(value, (v) => (typeof v === "bigint" ? v.toString() : v));
  return value;
}
const emit = (object) => process.stdout.write(JSON.stringify(object, jsonValue) + "\n");

const channels = new Map();        // channel id -> {topic, reader}
const subscriptions = new Map();   // subscription id -> channel id
const unadvertised = new Set();    // channel ids the server has withdrawn
let received = 0;

function connect() {
  let opened = false;
  const client = new FoxgloveClient({ ws: new WebSocket(url, ["foxglove.sdk.v1"]) });
  client.on("open", () => {
    opened = true;
    emit({ op: "open" });
  });
  client.on("error", (error) => {
    if (opened || Date.now() >= retryUntil) console.error(`viewer: ${error?.message ?? error}`);
  });
  client.on("close", (event) => {
    if (!opened && Date.now() < retryUntil) {
      setTimeout(connect, 50);
      return;
    }
    emit({ op: "close", code: event?.code ?? null, received });
    process.exit(0);
  });
  follow(client);
}

function follow(client) {
  // foxglove-sdk 0.30 can advertise a channel to a client a moment before it accepts subscriptions to it
  // ("Unknown channel ID: N" status): subscribe again shortly, as long as the channel is advertised
  client.on("status", (status) => {
    const unknown = /^Unknown channel ID: (\d+)/.exec(status.message ?? "");
    if (unknown && channels.has(Number(unknown[1])) && !unadvertised.has(Number(unknown[1]))) {
      const id = Number(unknown[1]);
      emit({ op: "resubscribe", topic: channels.get(id).topic, id });
      setTimeout(() => {
        if (!unadvertised.has(id)) subscriptions.set(client.subscribe(id), id);
      }, 20);
      return;
    }
    emit({ op: "status", level: status.level, message: status.message });
  });
client.on("serverInfo", (info) => emit({ op: "serverInfo", ...info }));
client.on("time", (event) => emit({ op: "time", time: event.timestamp }));
client.on("advertise", (list) => {
  for (const channel of list) {
    let reader = null;
    if (decode) {
      try {
        reader = new MessageReader(parse(channel.schema, { ros2: true }));
      } catch (error) {
        emit({ op: "schemaError", topic: channel.topic, error: String(error) });
      }
    }
    channels.set(channel.id, { topic: channel.topic, reader });
    emit({ op: "advertise", channel });
    subscriptions.set(client.subscribe(channel.id), channel.id);
  }
});
client.on("unadvertise", (ids) => {
  for (const id of ids) {
    // kept for decoding: messages already queued on the server's data plane may still follow
    unadvertised.add(id);
    emit({ op: "unadvertise", topic: channels.get(id)?.topic ?? null, id });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  received += 1;
  const channel = channels.get(subscriptions.get(subscriptionId));
  if (!decode) return;
  const out = { op: "message", topic: channel?.topic ?? null, logTime: timestamp, size: data.byteLength };
  try {
    out.data = channel.reader.readMessage(data);
  } catch (error) {
    out.error = String(error);
  }
  emit(out);
});
}

connect();

// SIGTERM/SIGINT: say how many were received, then leave
for (const signal of ["SIGINT", "SIGTERM"]) {
  process.on(signal, () => {
    emit({ op: "exit", received });
    process.exit(0);
  });
}
