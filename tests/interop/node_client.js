#!/usr/bin/env node
// A DigiTact client in Node.js, written only from the .proto: it streams a recorded robot log to the
// server in SampleBlock messages, subscribes to that robot's events, and prints what it received as
// JSON lines on stdout (one object per line, `type` says which). The cross-language test
// (test_node_client.py) compares its output with what the Python client gets for the same log.
//
//   node node_client.js --target 127.0.0.1:50051 --proto ../../proto/digitact/v1/digitact.proto \
//       --log DIR --robot-id node-robot [--block 25] [--reply ESTIMATE_REPLY_EACH_SAMPLE]
//
// DIR holds manifest.json ({"num_samples": n, "joints": 7, "arrays": {"t": "t.f64", "q": "q.f64", ...}})
// and one raw little-endian float64 file per array (q and the torques row by row, n x joints).
//
// It depends on as few fields of the contract as it can: RobotState.robot_id/reply/block, the
// SampleBlock columns, SubscribeRequest.robot_ids, the Event oneof's `digit`, `touch` (and, when the
// loaded proto has them, `robot` and `subscribed`), DigitEvent.digit, TouchEvent.kind (by name) and the
// events' t_start/t_end. Enums are read and written by name, never by number.

"use strict";

const fs = require("node:fs");
const path = require("node:path");
const { parseArgs } = require("node:util");

const grpc = require("@grpc/grpc-js");
const protoLoader = require("@grpc/proto-loader");

const PACKAGE = "digitact.v1";

/** Prints one JSON line. */
function emit(object) {
  process.stdout.write(JSON.stringify(object) + "\n");
}

/** Fails with a one-line message on stderr and exit status 1. */
function fail(message) {
  process.stderr.write(`node_client: ${message}\n`);
  process.exit(1);
}

function options() {
  const { values } = parseArgs({
    options: {
      target: { type: "string" },
      proto: { type: "string" },
      log: { type: "string" },
      "robot-id": { type: "string", default: "node-robot" },
      block: { type: "string", default: "25" },
      reply: { type: "string", default: "ESTIMATE_REPLY_EACH_SAMPLE" },
      // Without a `subscribed` event: how long to let the subscription open before streaming [s].
      "subscribe-delay-s": { type: "string", default: "0.5" },
      // Without a `robot` event: how long to keep listening after the robot stream ended [s].
      "settle-s": { type: "string", default: "1.5" },
      // With one: how long to wait for the robot's "disconnected" event at most [s].
      "robot-event-s": { type: "string", default: "10" },
      // With a `subscribed` event in the proto: how long the server may take to send it [s].
      "subscribed-timeout-s": { type: "string", default: "10" },
      "timeout-s": { type: "string", default: "60" },
    },
    strict: true,
  });
  for (const name of ["target", "proto", "log"]) {
    if (!values[name]) fail(`--${name} is required`);
  }
  return values;
}

/** The log's arrays as Float64Arrays, read explicitly little-endian (the writer's byte order). */
function readLog(dir) {
  const manifest = JSON.parse(fs.readFileSync(path.join(dir, "manifest.json"), "utf8"));
  const arrays = {};
  for (const [name, file] of Object.entries(manifest.arrays)) {
    const bytes = fs.readFileSync(path.join(dir, file));
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const values = new Float64Array(bytes.byteLength / 8);
    for (let i = 0; i < values.length; i++) values[i] = view.getFloat64(8 * i, true);
    const expected = name === "t" ? manifest.num_samples : manifest.num_samples * manifest.joints;
    if (values.length !== expected) fail(`${file}: ${values.length} values, expected ${expected}`);
    arrays[name] = values;
  }
  return { n: manifest.num_samples, joints: manifest.joints, arrays };
}

/** A time as seconds, whether the loaded proto has it as a double or a google.protobuf.Timestamp. */
function seconds(value) {
  if (value === null || value === undefined) return null;
  if (typeof value === "number") return value;
  if (typeof value === "object" && "seconds" in value) return Number(value.seconds) + (value.nanos || 0) * 1e-9;
  return Number(value);
}

/** An enum value's name without its type prefix (TOUCH_KIND_CONTACT_START -> CONTACT_START). */
function shortName(name, prefix) {
  return typeof name === "string" && name.startsWith(prefix) ? name.slice(prefix.length) : String(name);
}

function fieldNames(definition, typeName) {
  const type = definition[`${PACKAGE}.${typeName}`];
  if (!type || !type.type) fail(`the proto has no message ${PACKAGE}.${typeName}`);
  return new Set(type.type.field.map((field) => field.name));
}

function enumNames(definition, typeName) {
  const type = definition[`${PACKAGE}.${typeName}`];
  if (!type || !type.type) fail(`the proto has no enum ${PACKAGE}.${typeName}`);
  return new Set(type.type.value.map((value) => value.name));
}

/** Which payload an Event carries: the oneof's case when proto-loader names it, else the set field. */
function payloadOf(event, candidates) {
  for (const name of candidates) {
    if (event[name] !== null && event[name] !== undefined) return name;
  }
  return null;
}

async function main() {
  const args = options();
  const protoPath = path.resolve(args.proto);
  const definition = protoLoader.loadSync(protoPath, {
    keepCase: true, // the .proto's field names (robot_id), as every other language sees them
    enums: String, // enums by name: the test must not depend on their numbers
    longs: String,
    defaults: true,
    oneofs: true,
    // The directory above the package (proto/), so imports like "digitact/v1/..." resolve; Google's
    // well-known types (google/protobuf/timestamp.proto) come with protobufjs.
    includeDirs: [path.resolve(path.dirname(protoPath), "..", "..")],
  });
  const api = grpc.loadPackageDefinition(definition).digitact.v1;
  if (!api || !api.DigiTact) fail(`no service ${PACKAGE}.DigiTact in ${protoPath}`);

  const eventFields = fieldNames(definition, "Event");
  for (const name of ["digit", "touch"]) {
    if (!eventFields.has(name)) fail(`Event has no field ${name}`);
  }
  if (!fieldNames(definition, "RobotState").has("block")) fail("RobotState has no field block");
  if (!enumNames(definition, "EstimateReply").has(args.reply)) fail(`EstimateReply has no value ${args.reply}`);
  const hasSubscribed = eventFields.has("subscribed");
  const hasRobot = eventFields.has("robot");
  // The payloads an Event can carry: its message-typed fields (unset ones read as null), bar the
  // publication time, which may be a Timestamp message.
  const payloads = definition[`${PACKAGE}.Event`].type.field
    .filter((field) => field.type === "TYPE_MESSAGE" && field.name !== "published_at")
    .map((field) => field.name);

  const log = readLog(args.log);
  const robotId = args["robot-id"];
  const blockSize = Number(args.block);
  const client = new api.DigiTact(args.target, grpc.credentials.createInsecure());

  let phase = "subscribing";
  const timer = setTimeout(
    () => fail(`timed out after ${args["timeout-s"]} s while ${phase}`),
    1000 * Number(args["timeout-s"]),
  );

  // --- the subscription, open (and known to be live if the proto can say so) before any sample goes out
  let robotEnded = null;
  const robotGone = new Promise((resolve) => (robotEnded = resolve));
  let subscribedSeen = null;
  const subscribed = new Promise((resolve) => (subscribedSeen = resolve));
  const subscription = client.SubscribeEvents({ robot_ids: [robotId] });
  subscription.on("data", (event) => {
    // proto-loader names the oneof's case in a virtual field named like the oneof (`kind` today).
    const which = payloads.includes(event.kind) ? event.kind : payloadOf(event, payloads);
    if (which === "subscribed" || (hasSubscribed && event.subscribed === true)) {
      emit({ type: "subscribed", how: "event" });
      subscribedSeen();
    } else if (which === "digit") {
      const d = event.digit;
      emit({
        type: "digit",
        robot_id: event.robot_id,
        digit: d.digit,
        rejected: Boolean(d.rejected),
        t_start: seconds(d.t_start),
        t_end: seconds(d.t_end),
      });
    } else if (which === "touch") {
      const t = event.touch;
      emit({
        type: "touch",
        robot_id: event.robot_id,
        kind: shortName(t.kind, "TOUCH_KIND_"),
        t_start: seconds(t.t_start),
        t_end: seconds(t.t_end),
      });
    } else {
      emit({ type: "other", robot_id: event.robot_id, which });
      if (which === "robot" && event.robot && event.robot.connected === false && event.robot_id === robotId) {
        robotEnded();
      }
    }
  });
  subscription.on("error", (error) => {
    if (error.code !== grpc.status.CANCELLED) fail(`SubscribeEvents: ${error.code} ${error.details}`);
  });
  if (hasSubscribed) {
    // The contract says the first message is `subscribed`: a server that never sends it fails here,
    // rather than the test passing on a guessed delay.
    const limit = Number(args["subscribed-timeout-s"]);
    const late = new Promise((resolve) => setTimeout(() => resolve(false), 1000 * limit));
    if (!(await Promise.race([subscribed.then(() => true), late]))) {
      fail(`the proto's Event has \`subscribed\` but no such first message came within ${limit} s`);
    }
  } else {
    // No way to know the subscription is live: headers may only come with the first event, so give
    // the server a moment (as the Python tests do).
    await new Promise((resolve) => setTimeout(resolve, 1000 * Number(args["subscribe-delay-s"])));
    emit({ type: "subscribed", how: "delay" });
  }

  // --- the robot stream: blocks of `blockSize` samples, as fast as the transport takes them
  phase = "streaming the log";
  let replies = 0;
  let firstT = null;
  let lastT = null;
  const stream = client.StreamRobotState();
  const finished = new Promise((resolve, reject) => {
    stream.on("data", (estimate) => {
      replies += 1;
      lastT = seconds(estimate.t);
      if (firstT === null) firstT = lastT;
    });
    stream.on("status", (status) => (status.code === grpc.status.OK ? resolve() : reject(status)));
    stream.on("error", reject);
  });
  const { n, joints, arrays } = log;
  let messages = 0;
  for (let k0 = 0; k0 < n; k0 += blockSize) {
    const k1 = Math.min(k0 + blockSize, n);
    const block = {};
    for (const [name, values] of Object.entries(arrays)) {
      const width = name === "t" ? 1 : joints;
      block[name] = Array.from(values.subarray(k0 * width, k1 * width));
    }
    const message = k0 === 0 ? { robot_id: robotId, reply: args.reply, block } : { block };
    messages += 1;
    if (!stream.write(message)) {
      // Respect flow control: wait until the transport has room again.
      await new Promise((resolve) => stream.once("drain", resolve));
    }
  }
  stream.end();
  try {
    await finished;
  } catch (error) {
    fail(`StreamRobotState: ${error.code} ${error.details}`);
  }
  phase = "waiting for the last events";
  emit({ type: "replies", count: replies, messages, samples: n, first_t: firstT, last_t: lastT });

  // --- the last events: the robot's "disconnected" event comes after all of its others when the proto
  // has one; otherwise listen a little longer.
  const wait = (key) => new Promise((resolve) => setTimeout(() => resolve("settle"), 1000 * Number(args[key])));
  const how = hasRobot
    ? await Promise.race([robotGone.then(() => "robot_event"), wait("robot-event-s")])
    : await wait("settle-s");
  subscription.cancel();
  clearTimeout(timer);
  emit({ type: "done", how });
  client.close();
  // Exit once stdout is flushed: a closed channel's timers would keep the process alive for ~10 s more.
  process.stdout.write("", () => process.exit(0));
}

main().catch((error) => fail(error && error.stack ? error.stack : String(error)));
