#!/usr/bin/env node
// Open an fxsmc recording the way Foxglove does and check that every field is plottable.
//
// Usage: node check.mjs FILE.mcap
//
// Foxglove reads MCAP files with @mcap/core's McapIndexedReader and decompresses chunks with
// @mcap/support's handlers (zstd, lz4, bz2 as WebAssembly); the same packages are used here,
// with @mcap/nodejs's FileHandleReadable as the Node adaptor. None of this shares code with
// the Python mcap library that wrote the file.
//
// Checks:
// - the file opens with McapIndexedReader (magic, footer, summary, summary CRC) and has
//   statistics;
// - every channel has message encoding "json" and a schema with encoding "jsonschema", or
//   message encoding "ros1" and a "ros1msg" schema, which is parsed and decoded with
//   Foxglove's own ros1 packages (@foxglove/rosmsg, @foxglove/rosmsg-serialization);
//   topics are distinct, and so are the names of distinct schemas (Foxglove keeps one
//   datatype per schema name for all channels);
// - every schema passes the rule Foxglove applies to JSON-schema channels, restricted to what
//   a numeric plot needs: `"type": "object"` with `properties`, each property
//   `"type": "number"` or `"integer"` or `"type": "array"` of `"items": {"type": "number"}`
//   (or "integer") with `minItems == maxItems >= 1`; a type list such as ["number", "null"],
//   `oneOf`, nested objects, strings and booleans are refused;
// - every message (chunk CRCs checked) is UTF-8 JSON of an object holding exactly the schema's
//   properties: finite numbers, integers for "integer", arrays of the declared length. JSON
//   `null` is accepted only on a channel whose metadata says `nonfinite` is "null" (the
//   recorder's policy for NaN/Inf), and is counted; a ros1 message decodes to exactly the
//   definition's fields (float64 / int64 scalars, fixed-length float64 arrays), finite
//   unless the channel allows nonfinite values (then NaN/Inf are counted as "nulls");
// - log time == publish time == round(t * 1e9) ns (to 1 ns), strictly increasing per channel;
// - message counts per channel, the total and the first/last log time equal the statistics;
// - reading in time windows and reading backwards (as Foxglove does when seeking) give every
//   message once: the chunk indexes' time ranges are right;
// - the metadata records can be read;
// - the robot channels (frames, scene, URDF text in Foxglove's types) decode with Foxglove's
//   own schemas (./robot.mjs), and the attachments read with their CRCs checked.
//
// Prints one JSON line on success:
//   {"ok":true,"file":...,"library":...,"message_count":N (numeric channels),
//    "robot_message_count":N,"metadata":[...],
//    "topics":{"/joint_state":{"count":N,"schema":"fxsmc.joint_state","nulls":0,
//              "fields":["/joint_state.t","/joint_state.q[0]",...]}},
//    "robot":{"/tf":{"count":N,"schema":"foxglove.FrameTransforms","kind":...,...}},
//    "attachments":[{"name":"robot.urdf","media_type":...,"size":N,"text":...}]}
// and exits 0. On any problem: one line "check.mjs: FILE: problem" on stderr, exit 1.

import { open } from "node:fs/promises";

import { parse as parseRosMsg } from "@foxglove/rosmsg";
import { MessageReader as RosMessageReader } from "@foxglove/rosmsg-serialization";
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";

import { readAttachments, robotPlan } from "./robot.mjs";

class CheckError extends Error {}

function fail(message) {
  throw new CheckError(message);
}

const NUMERIC = new Set(["number", "integer"]);

/** The fields of one JSON schema: [{name, type: "number"|"integer", length: n | undefined}]. */
function schemaFields(schema, where) {
  if (schema === null || typeof schema !== "object" || Array.isArray(schema)) {
    fail(`${where}: schema is not a JSON object`);
  }
  if (schema.type !== "object") {
    fail(`${where}: schema must have "type": "object", got ${JSON.stringify(schema.type)}`);
  }
  const props = schema.properties;
  if (props === null || typeof props !== "object" || Array.isArray(props)) {
    fail(`${where}: schema has no "properties" object`);
  }
  const fields = [];
  for (const [name, prop] of Object.entries(props)) {
    const at = `${where}: property ${JSON.stringify(name)}`;
    if (prop === null || typeof prop !== "object" || Array.isArray(prop)) {
      fail(`${at} is not a schema object`);
    }
    if (prop.oneOf !== undefined || prop.anyOf !== undefined || prop.allOf !== undefined) {
      fail(`${at}: oneOf/anyOf/allOf is not a plottable numeric type`);
    }
    if (Array.isArray(prop.type)) {
      fail(`${at}: type list ${JSON.stringify(prop.type)} (Foxglove rejects type lists)`);
    }
    if (NUMERIC.has(prop.type)) {
      fields.push({ name, type: prop.type, length: undefined });
    } else if (prop.type === "array") {
      const items = prop.items;
      if (items === null || typeof items !== "object" || Array.isArray(items)) {
        fail(`${at}: array without an "items" schema object`);
      }
      if (Array.isArray(items.type)) {
        fail(`${at}: item type list ${JSON.stringify(items.type)} (Foxglove rejects type lists)`);
      }
      if (!NUMERIC.has(items.type)) {
        fail(`${at}: array items must be "number" or "integer", got ${JSON.stringify(items.type)}`);
      }
      const n = prop.maxItems;
      if (!Number.isInteger(n) || n < 1 || prop.minItems !== n) {
        fail(`${at}: array needs minItems == maxItems >= 1 (a fixed length), got ` +
          `minItems ${JSON.stringify(prop.minItems)}, maxItems ${JSON.stringify(n)}`);
      }
      fields.push({ name, type: items.type, length: n });
    } else {
      fail(`${at}: type ${JSON.stringify(prop.type)} is not numeric`);
    }
  }
  if (fields.length === 0) fail(`${where}: schema has no properties`);
  return fields;
}

/** The fields of one ros1msg definition, in the same form as schemaFields'. */
function ros1Fields(text, where) {
  let defs;
  try {
    defs = parseRosMsg(text);
  } catch (err) {
    fail(`${where}: @foxglove/rosmsg cannot parse the ros1msg schema: ${err.message}`);
  }
  if (defs.length !== 1) fail(`${where}: expected one message definition, got ${defs.length}`);
  const fields = [];
  for (const d of defs[0].definitions) {
    if (d.isConstant) continue;
    const at = `${where}: field ${JSON.stringify(d.name)}`;
    const type = d.type === "float64" ? "number" : d.type === "int64" ? "integer" : undefined;
    if (type === undefined) fail(`${at}: type ${d.type} is not float64 or int64`);
    if (d.isArray) {
      if (!Number.isInteger(d.arrayLength) || d.arrayLength < 1 || type !== "number") {
        fail(`${at}: only fixed-length float64 arrays are plottable vectors here`);
      }
      fields.push({ name: d.name, type, length: d.arrayLength });
    } else {
      fields.push({ name: d.name, type, length: undefined });
    }
  }
  if (fields.length === 0) fail(`${where}: schema has no fields`);
  return fields;
}

/** Checks one decoded ros1 number (int64 arrives as a BigInt); 1 if an allowed NaN/Inf. */
function checkRos1Number(value, type, nullable, at) {
  if (type === "integer") {
    if (typeof value !== "bigint") fail(`${at} is ${typeof value}, not an int64`);
    return 0;
  }
  if (typeof value !== "number") fail(`${at} is ${typeof value}, not a float64`);
  if (!Number.isFinite(value)) {
    if (nullable) return 1;
    fail(`${at} is ${value} (channel metadata does not allow nonfinite values)`);
  }
  return 0;
}

/** Checks one scalar JSON value; returns 1 if it is an allowed null, else 0. */
function checkNumber(value, type, nullable, at) {
  if (value === null) {
    if (nullable) return 1;
    fail(`${at} is null (channel metadata does not allow nonfinite "null")`);
  }
  if (typeof value !== "number" || !Number.isFinite(value)) {
    fail(`${at} is ${JSON.stringify(value)}, not a finite number`);
  }
  if (type === "integer" && !Number.isInteger(value)) {
    fail(`${at} is ${value}, not an integer`);
  }
  return 0;
}

function bigintJson(_key, value) {
  return typeof value === "bigint" ? value.toString() : value;
}

async function check(file) {
  let handle;
  try {
    handle = await open(file, "r");
  } catch (err) {
    fail(`cannot open: ${err.message}`);
  }
  try {
    const decompressHandlers = await loadDecompressHandlers();
    let reader;
    try {
      reader = await McapIndexedReader.Initialize({
        readable: new FileHandleReadable(handle),
        decompressHandlers,
      });
    } catch (err) {
      fail(`McapIndexedReader cannot open it: ${err.message}`);
    }
    const stats = reader.statistics;
    if (stats === undefined) fail("no statistics record in the summary");
    if (reader.chunkIndexes.length === 0) fail("no chunk indexes");

    // Channels and schemas, as Foxglove's parseChannel sees them.
    const plans = new Map(); // channel id -> {topic, schemaName, fields, nullable, ...}
    const topicsSeen = new Set();
    const schemaTextByName = new Map();
    const robots = new Map(); // channel id -> robotPlan (./robot.mjs) of a robot channel
    for (const channel of reader.channelsById.values()) {
      const where = `channel ${channel.id} ${JSON.stringify(channel.topic)}`;
      if (topicsSeen.has(channel.topic)) fail(`${where}: topic used by two channels`);
      topicsSeen.add(channel.topic);
      const ros1 = channel.messageEncoding === "ros1";
      if (channel.messageEncoding !== "json" && !ros1) {
        fail(`${where}: message encoding ${JSON.stringify(channel.messageEncoding)}, ` +
          'expected "json" or "ros1"');
      }
      const schema = reader.schemasById.get(channel.schemaId);
      if (channel.schemaId === 0 || schema === undefined) {
        fail(`${where}: no schema (schema id ${channel.schemaId})`);
      }
      const schemaEncoding = ros1 ? "ros1msg" : "jsonschema";
      if (schema.encoding !== schemaEncoding) {
        fail(`${where}: schema encoding ${JSON.stringify(schema.encoding)}, expected ` +
          `"${schemaEncoding}"`);
      }
      if (schema.name === "") fail(`${where}: empty schema name`);
      let text;
      let parsed;
      try {
        text = new TextDecoder("utf-8", { fatal: true }).decode(schema.data);
        parsed = ros1 ? undefined : JSON.parse(text);
      } catch (err) {
        fail(`${where}: schema ${JSON.stringify(schema.name)} is not UTF-8 ` +
          `${ros1 ? "text" : "JSON"}: ${err.message}`);
      }
      const previous = schemaTextByName.get(schema.name);
      if (previous !== undefined && previous !== text) {
        fail(`${where}: schema name ${JSON.stringify(schema.name)} is used for two different ` +
          "schemas (Foxglove keeps one datatype per name)");
      }
      schemaTextByName.set(schema.name, text);
      const robot = robotPlan({ where, schemaName: schema.name, encoding: channel.messageEncoding,
        schemaText: text, fail });
      if (robot !== undefined) {
        robots.set(channel.id, Object.assign(robot, { topic: channel.topic,
          schemaName: schema.name, lastLogTime: undefined }));
        continue;
      }
      const schemaWhere = `${where} schema ${JSON.stringify(schema.name)}`;
      const fields = ros1 ? ros1Fields(text, schemaWhere) : schemaFields(parsed, schemaWhere);
      if (!fields.some((f) => f.name === "t" && f.type === "number" && f.length === undefined)) {
        fail(`${where}: schema has no number property "t"`);
      }
      const paths = [];
      for (const f of fields) {
        if (f.length === undefined) paths.push(`${channel.topic}.${f.name}`);
        else for (let i = 0; i < f.length; i++) paths.push(`${channel.topic}.${f.name}[${i}]`);
      }
      plans.set(channel.id, {
        topic: channel.topic,
        schemaName: schema.name,
        fields,
        keys: fields.map((f) => f.name).sort().join("\u0000"),
        nullable: channel.metadata.get("nonfinite") === "null",
        ros1Reader: ros1 ? new RosMessageReader(parseRosMsg(text)) : undefined,
        paths,
        count: 0n,
        nulls: 0,
        lastLogTime: undefined,
      });
    }
    if (plans.size === 0) fail("no numeric channels");

    // Every message, in log-time order, chunk CRCs checked.
    const decoder = new TextDecoder("utf-8", { fatal: true });
    let total = 0n;
    let first;
    let last;
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      const robot = robots.get(message.channelId);
      if (robot !== undefined) {
        const at = `${robot.topic} message ${robot.count} (log time ${message.logTime})`;
        if (message.publishTime !== message.logTime) fail(`${at}: publish time != log time`);
        if (robot.lastLogTime !== undefined && message.logTime <= robot.lastLogTime) {
          fail(`${at}: log time does not increase`);
        }
        robot.lastLogTime = message.logTime;
        robot.check(message.data, message.logTime, at);
        total += 1n;
        if (first === undefined || message.logTime < first) first = message.logTime;
        if (last === undefined || message.logTime > last) last = message.logTime;
        continue;
      }
      const plan = plans.get(message.channelId);
      if (plan === undefined) fail(`message on unknown channel id ${message.channelId}`);
      const where = `${plan.topic} message ${plan.count} (log time ${message.logTime})`;
      let value;
      if (plan.ros1Reader !== undefined) {
        try {
          value = plan.ros1Reader.readMessage(message.data);
        } catch (err) {
          fail(`${where}: @foxglove/rosmsg-serialization cannot decode it: ${err.message}`);
        }
        // the reader reads fixed-size fields without checking for bytes left over
        const size = plan.fields.reduce((n, f) => n + 8 * (f.length ?? 1), 0);
        if (message.data.byteLength !== size) {
          fail(`${where}: ${message.data.byteLength} bytes, the definition needs ${size}`);
        }
      } else {
        try {
          value = JSON.parse(decoder.decode(message.data));
        } catch (err) {
          fail(`${where}: not UTF-8 JSON: ${err.message}`);
        }
      }
      if (value === null || typeof value !== "object" || Array.isArray(value)) {
        fail(`${where}: not a JSON object`);
      }
      if (Object.keys(value).sort().join("\u0000") !== plan.keys) {
        fail(`${where}: keys ${JSON.stringify(Object.keys(value))} differ from the schema's ` +
          JSON.stringify(plan.fields.map((f) => f.name)));
      }
      for (const f of plan.fields) {
        const v = value[f.name];
        const at = `${where}: ${f.name}`;
        if (plan.ros1Reader !== undefined) {
          const nullable = plan.nullable && f.name !== "t";
          if (f.length === undefined) {
            plan.nulls += checkRos1Number(v, f.type, nullable, at);
          } else {
            if (!(v instanceof Float64Array)) fail(`${at} is not a float64 array`);
            if (v.length !== f.length) fail(`${at} has ${v.length} items, schema says ${f.length}`);
            for (let i = 0; i < v.length; i++) {
              plan.nulls += checkRos1Number(v[i], f.type, nullable, `${at}[${i}]`);
            }
          }
          continue;
        }
        if (f.length === undefined) {
          plan.nulls += checkNumber(v, f.type, plan.nullable && f.name !== "t", at);
        } else {
          if (!Array.isArray(v)) fail(`${at} is ${JSON.stringify(v)}, not an array`);
          if (v.length !== f.length) fail(`${at} has ${v.length} items, schema says ${f.length}`);
          for (let i = 0; i < v.length; i++) {
            plan.nulls += checkNumber(v[i], f.type, plan.nullable, `${at}[${i}]`);
          }
        }
      }
      const ns = BigInt(Math.round(value.t * 1e9));
      const diff = message.logTime - ns;
      if (diff > 1n || diff < -1n) {
        fail(`${where}: log time differs from t = ${value.t} s by ${diff} ns`);
      }
      if (message.publishTime !== message.logTime) {
        fail(`${where}: publish time ${message.publishTime} != log time`);
      }
      if (plan.lastLogTime !== undefined && message.logTime <= plan.lastLogTime) {
        fail(`${where}: log time does not increase (previous ${plan.lastLogTime})`);
      }
      plan.lastLogTime = message.logTime;
      plan.count += 1n;
      total += 1n;
      if (first === undefined || message.logTime < first) first = message.logTime;
      if (last === undefined || message.logTime > last) last = message.logTime;
    }

    // Compare with the statistics record.
    if (stats.messageCount !== total) {
      fail(`read ${total} messages, statistics say ${stats.messageCount}`);
    }
    for (const [id, plan] of plans) {
      const expected = stats.channelMessageCounts.get(id) ?? 0n;
      if (expected !== plan.count) {
        fail(`${plan.topic}: read ${plan.count} messages, statistics say ${expected}`);
      }
      if (plan.count === 0n) fail(`${plan.topic}: no messages`);
    }
    for (const [id, robot] of robots) {
      const expected = stats.channelMessageCounts.get(id) ?? 0n;
      if (expected !== BigInt(robot.count)) {
        fail(`${robot.topic}: read ${robot.count} messages, statistics say ${expected}`);
      }
    }
    for (const id of stats.channelMessageCounts.keys()) {
      if (!plans.has(id) && !robots.has(id)) fail(`statistics count messages on unknown channel id ${id}`);
    }
    if (stats.channelCount !== plans.size + robots.size) {
      fail(`${plans.size + robots.size} channels, statistics say ${stats.channelCount}`);
    }
    if (total > 0n && (stats.messageStartTime !== first || stats.messageEndTime !== last)) {
      fail(`messages span ${first}..${last} ns, statistics say ` +
        `${stats.messageStartTime}..${stats.messageEndTime}`);
    }

    // Foxglove reads time windows (block loading, seeking) and backwards (the latest message
    // before a time): the chunk indexes must place every message in its window.
    const windows = 7n;
    let windowed = 0n;
    for (let i = 0n; i < windows; i++) {
      const start = first + ((last - first) * i) / windows;
      const end = i === windows - 1n ? last : first + ((last - first) * (i + 1n)) / windows - 1n;
      if (end < start) continue;
      for await (const m of reader.readMessages({ startTime: start, endTime: end })) {
        if (m.logTime < start || m.logTime > end) {
          fail(`time window ${start}..${end} ns returned a message at ${m.logTime} ns`);
        }
        windowed += 1n;
      }
    }
    if (windowed !== total) fail(`reading in ${windows} time windows gave ${windowed} of ${total} messages`);
    let backwards = 0n;
    let previous;
    for await (const m of reader.readMessages({ reverse: true })) {
      if (previous !== undefined && m.logTime > previous) fail("reverse reading is not in time order");
      previous = m.logTime;
      backwards += 1n;
    }
    if (backwards !== total) fail(`reading backwards gave ${backwards} of ${total} messages`);

    const metadata = [];
    for await (const record of reader.readMetadata()) metadata.push(record.name);

    const attachments = await readAttachments(reader);
    if (BigInt(attachments.length) !== BigInt(stats.attachmentCount)) {
      fail(`${attachments.length} attachments, statistics say ${stats.attachmentCount}`);
    }
    const robotCount = [...robots.values()].reduce((n, r) => n + r.count, 0);
    const robotTopics = {};
    for (const r of robots.values()) {
      robotTopics[r.topic] = { count: r.count, schema: r.schemaName, kind: r.kind,
        transforms: r.transforms, points: r.points, frames: [...r.frames].sort(),
        text: r.text };
    }
    const topics = {};
    for (const plan of [...plans.values()].sort((a, b) => (a.topic < b.topic ? -1 : 1))) {
      topics[plan.topic] = {
        count: Number(plan.count),
        schema: plan.schemaName,
        nulls: plan.nulls,
        fields: plan.paths,
      };
    }
    return {
      ok: true,
      file,
      library: reader.header.library,
      message_count: Number(total) - robotCount, // of the numeric channels
      robot_message_count: robotCount,
      chunk_count: reader.chunkIndexes.length,
      metadata,
      topics,
      robot: robotTopics,
      attachments,
    };
  } finally {
    await handle.close();
  }
}

const args = process.argv.slice(2);
if (args.length !== 1) {
  process.stderr.write("usage: node check.mjs FILE.mcap\n");
  process.exit(1);
}
try {
  const summary = await check(args[0]);
  process.stdout.write(`${JSON.stringify(summary, bigintJson)}\n`);
  process.exit(0);
} catch (err) {
  // Errors of the MCAP packages (CRC mismatch, bad record, ...) are problems of the file too.
  const text = err instanceof CheckError ? err.message : `${err?.message ?? err}`;
  process.stderr.write(`check.mjs: ${args[0]}: ${text}\n`);
  process.exit(1);
}
