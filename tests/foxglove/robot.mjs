// The robot channels of an fxsmc recording, checked against Foxglove's own schemas.
//
// A channel whose schema is named like one of Foxglove's well-known types used for the
// robot (foxglove.FrameTransforms, foxglove.SceneUpdate, std_msgs/String in JSON;
// foxglove_msgs/FrameTransforms, foxglove_msgs/SceneUpdate, std_msgs/String in ros1) is not
// a numeric plot channel: check.mjs hands it to `robotPlan`, which
// - compares the recording's schema with the one in @foxglove/schemas (Foxglove's published
//   JSON schemas; its ros1 definitions from `generateRosMsgMergedSchema`), field by field
//   (names, types, arrays, nested types, enum values; comments, titles and descriptions
//   ignored), and
// - decodes every message with Foxglove's schema: JSON validated against Foxglove's JSON
//   schema (types, required fields, enum values, integer ranges); ros1 read with
//   @foxglove/rosmsg-serialization's MessageReader built from Foxglove's definition and
//   written back with its MessageWriter, which must give the same bytes (no bytes left over);
// - for FrameTransforms and SceneUpdate, each header time equals the message's log time.
import { createRequire } from "node:module";

import { parse as parseRosMsg } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg-serialization";

const require = createRequire(import.meta.url);
const foxgloveJson = require("@foxglove/schemas/jsonschema");
const foxgloveInternal = require("@foxglove/schemas/internal");

const STRING_JSON = {
  type: "object",
  properties: { data: { type: "string" } },
};
const STRING_ROS1 = "string data\n";

// schema name -> [Foxglove type, encoding]
export const ROBOT_SCHEMAS = new Map([
  ["foxglove.FrameTransforms", ["FrameTransforms", "json"]],
  ["foxglove.SceneUpdate", ["SceneUpdate", "json"]],
  ["foxglove_msgs/FrameTransforms", ["FrameTransforms", "ros1"]],
  ["foxglove_msgs/SceneUpdate", ["SceneUpdate", "ros1"]],
  ["std_msgs/String", ["String", undefined]],
]);

/** A JSON schema reduced to what decides how a message parses. */
function shape(s) {
  if (s === undefined) return undefined;
  if (Array.isArray(s.oneOf)) return { enum: s.oneOf.map((o) => o.const) };
  const out = { type: s.type };
  if (s.contentEncoding !== undefined) out.contentEncoding = s.contentEncoding;
  if (s.properties !== undefined) {
    out.properties = Object.fromEntries(
      Object.entries(s.properties).map(([k, v]) => [k, shape(v)]),
    );
  }
  if (s.items !== undefined) out.items = shape(s.items);
  return out;
}

/** ros1 definitions reduced to their fields (comments dropped), by type name. */
function rosShape(text) {
  return parseRosMsg(text).map((d) => ({
    name: d.name ?? "",
    fields: d.definitions.map((f) => ({
      name: f.name, type: f.type, isArray: Boolean(f.isArray), isComplex: Boolean(f.isComplex),
      arrayLength: f.arrayLength, isConstant: Boolean(f.isConstant), value: f.value,
    })),
  }));
}

function same(a, b) {
  return JSON.stringify(a) === JSON.stringify(b);
}

/** Validates a JSON value against a (Foxglove) JSON schema; throws naming the path. */
function validate(schema, value, at, fail) {
  if (Array.isArray(schema.oneOf)) {
    if (!schema.oneOf.some((o) => o.const === value)) fail(`${at}: ${value} is not an enum value`);
    return;
  }
  switch (schema.type) {
    case "object": {
      if (value === null || typeof value !== "object" || Array.isArray(value)) {
        fail(`${at}: not an object`);
      }
      for (const key of schema.required ?? []) {
        if (!(key in value)) fail(`${at}: missing required field ${key}`);
      }
      for (const [key, v] of Object.entries(value)) {
        const sub = schema.properties?.[key];
        if (sub === undefined) fail(`${at}: field ${key} is not in Foxglove's schema`);
        validate(sub, v, `${at}.${key}`, fail);
      }
      return;
    }
    case "array":
      if (!Array.isArray(value)) fail(`${at}: not an array`);
      value.forEach((v, i) => validate(schema.items, v, `${at}[${i}]`, fail));
      return;
    case "number":
      if (typeof value !== "number" || !Number.isFinite(value)) fail(`${at}: not a finite number`);
      return;
    case "integer":
      if (!Number.isInteger(value)) fail(`${at}: not an integer`);
      if (schema.minimum !== undefined && value < schema.minimum) fail(`${at}: below minimum`);
      if (schema.maximum !== undefined && value > schema.maximum) fail(`${at}: above maximum`);
      return;
    case "string":
      if (typeof value !== "string") fail(`${at}: not a string`);
      return;
    case "boolean":
      if (typeof value !== "boolean") fail(`${at}: not a boolean`);
      return;
    default:
      fail(`${at}: unknown schema type ${schema.type}`);
  }
}

function stampNs(time) {
  // JSON {sec, nsec}; ros1 {sec, nsec} from rosmsg-serialization
  return BigInt(time.sec) * 1000000000n + BigInt(time.nsec);
}

/**
 * The plan for a robot channel, or undefined if `schemaName` is not one.
 * Returns {kind, check(data, logTime), count, encoding}.
 */
export function robotPlan({ where, schemaName, encoding, schemaText, fail }) {
  const known = ROBOT_SCHEMAS.get(schemaName);
  if (known === undefined) return undefined;
  const [kind, expectedEncoding] = known;
  if (expectedEncoding !== undefined && expectedEncoding !== encoding) {
    fail(`${where}: schema ${schemaName} with message encoding ${encoding}`);
  }
  let decode;
  if (encoding === "json") {
    const theirs = kind === "String" ? STRING_JSON : foxgloveJson[kind];
    if (!same(shape(JSON.parse(schemaText)), shape(theirs))) {
      fail(`${where}: JSON schema ${schemaName} differs from Foxglove's ${kind}`);
    }
    const decoder = new TextDecoder("utf-8", { fatal: true });
    decode = (data, at) => {
      const value = JSON.parse(decoder.decode(data));
      validate(theirs, value, at, fail);
      return value;
    };
  } else {
    const theirText = kind === "String" ? STRING_ROS1 : foxgloveInternal.generateRosMsgMergedSchema(
      foxgloveInternal.foxgloveMessageSchemas[kind], { rosVersion: 1 });
    if (!same(rosShape(schemaText), rosShape(theirText))) {
      fail(`${where}: ros1msg ${schemaName} differs from Foxglove's foxglove_msgs ${kind}`);
    }
    const defs = parseRosMsg(theirText);
    const reader = new MessageReader(defs);
    const writer = new MessageWriter(defs);
    decode = (data, at) => {
      const value = reader.readMessage(data);
      const again = writer.writeMessage(value);
      if (Buffer.compare(Buffer.from(again), Buffer.from(data)) !== 0) {
        fail(`${at}: Foxglove's ros1 writer does not give the message's bytes back`);
      }
      return value;
    };
  }
  const plan = { kind, count: 0, transforms: 0, points: 0, frames: new Set() };
  plan.check = (data, logTime, at) => {
    let value;
    try {
      value = decode(data, at);
    } catch (err) {
      fail(`${at}: cannot decode with Foxglove's ${kind} schema: ${err.message}`);
    }
    if (kind === "FrameTransforms") {
      if (value.transforms.length === 0) fail(`${at}: no transforms`);
      for (const tr of value.transforms) {
        if (stampNs(tr.timestamp) !== logTime) fail(`${at}: transform time != log time`);
        plan.frames.add(`${tr.parent_frame_id}>${tr.child_frame_id}`);
      }
      plan.transforms += value.transforms.length;
    } else if (kind === "SceneUpdate") {
      for (const e of value.entities) {
        if (stampNs(e.timestamp) !== logTime) fail(`${at}: entity time != log time`);
        for (const line of e.lines) plan.points += line.points.length;
      }
    } else if (typeof value.data !== "string" || value.data.length === 0) {
      fail(`${at}: empty string`);
    } else {
      plan.text = value.data;
    }
    plan.count += 1;
  };
  return plan;
}

/** The attachments of a recording: [{name, media_type, size, text_start}], CRCs checked. */
export async function readAttachments(reader) {
  const out = [];
  for await (const a of reader.readAttachments({ validateCrcs: true })) {
    out.push({
      name: a.name,
      media_type: a.mediaType,
      size: a.data.byteLength,
      text: new TextDecoder("utf-8", { fatal: true }).decode(a.data),
    });
  }
  if (out.length !== reader.attachmentIndexes.length) {
    throw new Error(`read ${out.length} attachments, ${reader.attachmentIndexes.length} indexed`);
  }
  return out;
}
