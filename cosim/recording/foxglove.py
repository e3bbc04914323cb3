"""Foxglove's well-known schemas for the robot channels: frames, scene lines, the URDF text.

    FRAME_TRANSFORMS, SCENE_UPDATE, STRING          # the three message types used
    schema_of(FRAME_TRANSFORMS, "json")             # (name, schema encoding, bytes)
    encode(FRAME_TRANSFORMS, message, "ros1")       # one payload

A recording may carry, beside its numeric ``fxsmc.*`` channels, three channels in the
types Foxglove's 3-D panel reads with no set-up: ``foxglove.FrameTransforms`` (the link
frames), ``foxglove.SceneUpdate`` (line primitives: the reference path, the tool's trail)
and ``std_msgs/String`` (the URDF text in ``data``, the one schema the URDF layer takes as a
topic source). They are written in the recording's encoding: JSON with a JSON schema
(titles ``foxglove.*``) or ros1 with a ros1msg definition (``foxglove_msgs/*``,
``geometry_msgs/*``, ``std_msgs/String``).

The types are transcribed here from the field lists of Foxglove's schema definitions (field
names, order, types, enum values); tests/foxglove/check.mjs compares them, in both
encodings, with the schemas in Foxglove's own ``@foxglove/schemas`` package.

A message is a plain dict (``{"transforms": [{"timestamp": {"sec": 0, "nsec": 0}, ...}]}``);
a field left out is written as its zero value (0, "", false, [] or a zeroed struct).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from typing import Any, Final

from cosim.recording.channel import Encoding

# A type: (json title, ros1 name, fields). A field: (name, type, constants) where type is a
# primitive ("float64", "uint8", "uint32", "bool", "string", "time", "duration", "bytes" for
# uint8[]), a struct key of TYPES, or either with "[]" (a variable-length array).
_PRIMITIVES: Final = ("float64", "uint8", "uint32", "bool", "string", "time", "duration",
                      "bytes")


def _f(name: str, kind: str, **constants: int) -> tuple[str, str, dict[str, int]]:
    return name, kind, constants


_XYZ = [_f("x", "float64"), _f("y", "float64"), _f("z", "float64")]
TYPES: Final[dict[str, tuple[str, str, list[tuple[str, str, dict[str, int]]]]]] = {
    "Vector3": ("foxglove.Vector3", "geometry_msgs/Vector3", _XYZ),
    "Point3": ("foxglove.Point3", "geometry_msgs/Point", _XYZ),
    "Quaternion": ("foxglove.Quaternion", "geometry_msgs/Quaternion",
                   [*_XYZ, _f("w", "float64")]),
    # foxglove.Pose's position is a Vector3, ROS 1's a Point: the same three float64
    "Pose": ("foxglove.Pose", "geometry_msgs/Pose",
             [_f("position", "Point3"), _f("orientation", "Quaternion")]),
    "Color": ("foxglove.Color", "foxglove_msgs/Color",
              [_f("r", "float64"), _f("g", "float64"), _f("b", "float64"), _f("a", "float64")]),
    "KeyValuePair": ("foxglove.KeyValuePair", "foxglove_msgs/KeyValuePair",
                     [_f("key", "string"), _f("value", "string")]),
    "FrameTransform": ("foxglove.FrameTransform", "foxglove_msgs/FrameTransform", [
        _f("timestamp", "time"), _f("parent_frame_id", "string"),
        _f("child_frame_id", "string"), _f("translation", "Vector3"),
        _f("rotation", "Quaternion")]),
    "FrameTransforms": ("foxglove.FrameTransforms", "foxglove_msgs/FrameTransforms",
                        [_f("transforms", "FrameTransform[]")]),
    "SceneEntityDeletion": ("foxglove.SceneEntityDeletion", "foxglove_msgs/SceneEntityDeletion",
                            [_f("timestamp", "time"),
                             _f("type", "uint8", MATCHING_ID=0, ALL=1), _f("id", "string")]),
    "ArrowPrimitive": ("foxglove.ArrowPrimitive", "foxglove_msgs/ArrowPrimitive", [
        _f("pose", "Pose"), _f("shaft_length", "float64"), _f("shaft_diameter", "float64"),
        _f("head_length", "float64"), _f("head_diameter", "float64"), _f("color", "Color")]),
    "CubePrimitive": ("foxglove.CubePrimitive", "foxglove_msgs/CubePrimitive", [
        _f("pose", "Pose"), _f("size", "Vector3"), _f("color", "Color")]),
    "SpherePrimitive": ("foxglove.SpherePrimitive", "foxglove_msgs/SpherePrimitive", [
        _f("pose", "Pose"), _f("size", "Vector3"), _f("color", "Color")]),
    "CylinderPrimitive": ("foxglove.CylinderPrimitive", "foxglove_msgs/CylinderPrimitive", [
        _f("pose", "Pose"), _f("size", "Vector3"), _f("bottom_scale", "float64"),
        _f("top_scale", "float64"), _f("color", "Color")]),
    "LinePrimitive": ("foxglove.LinePrimitive", "foxglove_msgs/LinePrimitive", [
        _f("type", "uint8", LINE_STRIP=0, LINE_LOOP=1, LINE_LIST=2), _f("pose", "Pose"),
        _f("thickness", "float64"), _f("scale_invariant", "bool"),
        _f("points", "Point3[]"), _f("color", "Color"), _f("colors", "Color[]"),
        _f("indices", "uint32[]")]),
    "TriangleListPrimitive": ("foxglove.TriangleListPrimitive",
                              "foxglove_msgs/TriangleListPrimitive", [
        _f("pose", "Pose"), _f("points", "Point3[]"), _f("color", "Color"),
        _f("colors", "Color[]"), _f("indices", "uint32[]")]),
    "TextPrimitive": ("foxglove.TextPrimitive", "foxglove_msgs/TextPrimitive", [
        _f("pose", "Pose"), _f("billboard", "bool"), _f("font_size", "float64"),
        _f("scale_invariant", "bool"), _f("color", "Color"), _f("text", "string")]),
    "ModelPrimitive": ("foxglove.ModelPrimitive", "foxglove_msgs/ModelPrimitive", [
        _f("pose", "Pose"), _f("scale", "Vector3"), _f("color", "Color"),
        _f("override_color", "bool"), _f("url", "string"), _f("media_type", "string"),
        _f("data", "bytes")]),
    "SceneEntity": ("foxglove.SceneEntity", "foxglove_msgs/SceneEntity", [
        _f("timestamp", "time"), _f("frame_id", "string"), _f("id", "string"),
        _f("lifetime", "duration"), _f("frame_locked", "bool"),
        _f("metadata", "KeyValuePair[]"), _f("arrows", "ArrowPrimitive[]"),
        _f("cubes", "CubePrimitive[]"), _f("spheres", "SpherePrimitive[]"),
        _f("cylinders", "CylinderPrimitive[]"), _f("lines", "LinePrimitive[]"),
        _f("triangles", "TriangleListPrimitive[]"), _f("texts", "TextPrimitive[]"),
        _f("models", "ModelPrimitive[]")]),
    "SceneUpdate": ("foxglove.SceneUpdate", "foxglove_msgs/SceneUpdate", [
        _f("deletions", "SceneEntityDeletion[]"), _f("entities", "SceneEntity[]")]),
    # the URDF layer's topic source: ROS's std_msgs/String under both encodings
    "String": ("std_msgs/String", "std_msgs/String", [_f("data", "string")]),
}
FRAME_TRANSFORMS: Final = "FrameTransforms"
SCENE_UPDATE: Final = "SceneUpdate"
STRING: Final = "String"
SCHEMA_NAMES: Final = frozenset(name for key in (FRAME_TRANSFORMS, SCENE_UPDATE, STRING)
                                for name in TYPES[key][:2])


def _split(kind: str) -> tuple[str, bool]:
    return (kind[:-2], True) if kind.endswith("[]") else (kind, False)


# -------------------------------------------------------------------------- JSON schema
def _json_type(kind: str, constants: Mapping[str, int]) -> dict[str, Any]:
    base, is_array = _split(kind)
    if base == "float64":
        item: dict[str, Any] = {"type": "number"}
    elif base in ("uint8", "uint32"):
        item = {"type": "integer", "minimum": 0}
        if constants:  # an enum, as Foxglove writes one
            item = {"oneOf": [{"title": k, "const": v} for k, v in constants.items()]}
    elif base == "bool":
        item = {"type": "boolean"}
    elif base == "string":
        item = {"type": "string"}
    elif base == "bytes":
        item = {"type": "string", "contentEncoding": "base64"}
    elif base in ("time", "duration"):
        sec: dict[str, Any] = {"type": "integer"} | ({"minimum": 0} if base == "time" else {})
        item = {"type": "object", "title": base, "properties": {
            "sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
    else:
        item = _json_struct(base)
    return {"type": "array", "items": item} if is_array else item


def _json_struct(key: str) -> dict[str, Any]:
    title, _ros1, fields = TYPES[key]
    return {"title": title, "type": "object",
            "properties": {name: _json_type(kind, c) for name, kind, c in fields},
            "required": [name for name, _, _ in fields]}


# -------------------------------------------------------------------------- ros1msg
_ROS1_PRIMITIVE: Final = {"float64": "float64", "uint8": "uint8", "uint32": "uint32",
                          "bool": "bool", "string": "string", "time": "time",
                          "duration": "duration", "bytes": "uint8[]"}


def _ros1_text(key: str) -> str:
    """The merged ros1msg definition (the message, then each dependency once, as MSG: blocks)."""
    order: list[str] = []

    def visit(k: str) -> None:
        if k in order:
            return
        order.append(k)
        for _name, kind, _c in TYPES[k][2]:
            base, _ = _split(kind)
            if base not in _PRIMITIVES:
                visit(base)

    visit(key)
    blocks = []
    for k in order:
        lines = [] if k == key else ["MSG: " + TYPES[k][1]]
        for name, kind, constants in TYPES[k][2]:
            base, is_array = _split(kind)
            for cname, value in constants.items():
                lines.append(f"{_ROS1_PRIMITIVE[base]} {cname}={value}")
            ros_type = _ROS1_PRIMITIVE.get(base) or TYPES[base][1]
            lines.append(f"{ros_type}{'[]' if is_array else ''} {name}")
        blocks.append("\n".join(lines) + "\n")
    return ("=" * 80 + "\n").join(blocks)


def schema_of(key: str, encoding: Encoding) -> tuple[str, str, bytes]:
    """(schema name, schema encoding, schema data) of type ``key`` in ``encoding``."""
    title, ros1_name, _ = TYPES[key]
    if encoding == "json":
        return title, "jsonschema", json.dumps(_json_struct(key), separators=(",", ":")).encode()
    return ros1_name, "ros1msg", _ros1_text(key).encode()


# -------------------------------------------------------------------------- messages
def encode(key: str, message: Mapping[str, Any], encoding: Encoding) -> bytes:
    """One message of type ``key``: compact JSON (floats round-trip) or ros1's serialization."""
    if encoding == "json":
        return json.dumps(_json_value(key, message), separators=(",", ":")).encode()
    out: list[bytes] = []
    _ros1_struct(key, message, out)
    return b"".join(out)


def _json_value(key: str, message: Mapping[str, Any]) -> dict[str, Any]:
    fields = TYPES[key][2]
    unknown = set(message) - {name for name, _, _ in fields}
    if unknown:
        raise ValueError(f"{TYPES[key][0]}: unknown field(s) {sorted(unknown)}")
    out: dict[str, Any] = {}
    for name, kind, _c in fields:
        base, is_array = _split(kind)
        value = message.get(name)
        if is_array:
            out[name] = [_json_scalar(base, v) for v in (value or ())]
        else:
            out[name] = _json_scalar(base, value)
    return out


def _json_scalar(base: str, value: Any) -> Any:
    if base == "float64":
        return float(value or 0.0)
    if base in ("uint8", "uint32"):
        return int(value or 0)
    if base == "bool":
        return bool(value)
    if base == "string":
        return str(value or "")
    if base == "bytes":
        if value:
            raise ValueError("embedded model data is not written by fxsmc")
        return ""
    if base in ("time", "duration"):
        value = value or {}
        return {"sec": int(value.get("sec", 0)), "nsec": int(value.get("nsec", 0))}
    return _json_value(base, value or {})


def _flat(key: str) -> struct.Struct | None:
    """The packing of a struct whose fields are all float64 (Vector3, Quaternion, Color ...)."""
    fields = TYPES[key][2]
    if all(kind == "float64" for _, kind, _ in fields):
        return struct.Struct("<" + "d" * len(fields))
    return None


# key -> (field names, their packing) for the all-float64 structs: one pack call per value
_FLAT: Final = {key: (tuple(name for name, _, _ in TYPES[key][2]), packer)
                for key in TYPES if (packer := _flat(key)) is not None}


def _flat_values(key: str, names: tuple[str, ...], value: Mapping[str, Any] | None
                 ) -> list[float]:
    value = value or {}
    if not value.keys() <= set(names):
        unknown = set(value) - set(names)
        raise ValueError(f"{TYPES[key][1]}: unknown field(s) {sorted(unknown)}")
    return [float(value.get(name) or 0.0) for name in names]


def _ros1_struct(key: str, message: Mapping[str, Any], out: list[bytes]) -> None:
    fields = TYPES[key][2]
    unknown = set(message) - {name for name, _, _ in fields}
    if unknown:
        raise ValueError(f"{TYPES[key][1]}: unknown field(s) {sorted(unknown)}")
    for name, kind, _c in fields:
        base, is_array = _split(kind)
        value = message.get(name)
        if is_array:
            items = list(value or ())
            out.append(struct.pack("<I", len(items)))
            if base == "uint32":
                out.append(struct.pack(f"<{len(items)}I", *items))
            elif base in _FLAT:  # e.g. a line's points: all of them in one pack call
                names, packer = _FLAT[base]
                flat: list[float] = []
                for item in items:
                    flat.extend(_flat_values(base, names, item))
                out.append(struct.pack(f"<{len(flat)}d", *flat))
            else:
                for item in items:
                    _ros1_scalar(base, item, out)
        else:
            _ros1_scalar(base, value, out)


def _ros1_scalar(base: str, value: Any, out: list[bytes]) -> None:
    if base == "float64":
        out.append(struct.pack("<d", float(value or 0.0)))
    elif base == "uint8":
        out.append(struct.pack("<B", int(value or 0)))
    elif base == "uint32":
        out.append(struct.pack("<I", int(value or 0)))
    elif base == "bool":
        out.append(b"\x01" if value else b"\x00")
    elif base == "string":
        data = str(value or "").encode("utf-8")
        out.append(struct.pack("<I", len(data)) + data)
    elif base == "bytes":
        if value:
            raise ValueError("embedded model data is not written by fxsmc")
        out.append(b"\x00\x00\x00\x00")
    elif base in ("time", "duration"):
        value = value or {}
        fmt = "<II" if base == "time" else "<iI"
        out.append(struct.pack(fmt, int(value.get("sec", 0)), int(value.get("nsec", 0))))
    elif base in _FLAT:
        names, packer = _FLAT[base]
        out.append(packer.pack(*_flat_values(base, names, value)))
    else:
        _ros1_struct(base, value or {}, out)


def frame_transforms_ros1(ns, parents, children, translation, rotation) -> list[bytes]:
    """The ros1 payloads of K FrameTransforms messages with the same F links, at once:
    `encode(FRAME_TRANSFORMS, ..., "ros1")` of each, byte for byte, as one numpy array.

    ns (K,) int log times (each transform's timestamp); parents, children: F link names;
    translation (K, F, 3) [m], rotation (K, F, 4) (x, y, z, w)."""
    import numpy as np

    ns = np.asarray(ns, dtype=np.int64)
    # + 0.0: -0.0 becomes 0.0, as `encode`'s ``float(value or 0.0)`` writes it
    tr = np.asarray(translation, dtype=np.float64) + 0.0
    rot = np.asarray(rotation, dtype=np.float64) + 0.0
    K, F = ns.shape[0], len(children)
    if tr.shape != (K, F, 3) or rot.shape != (K, F, 4) or len(parents) != F:
        raise ValueError(f"frame_transforms_ros1: {K} times and {F} links, but translation "
                         f"{tr.shape}, rotation {rot.shape}, {len(parents)} parents")
    if K and int(ns.min()) < 0:
        raise ValueError("frame_transforms_ros1: negative time")
    parts: list[tuple] = [("count", "<u4")]
    names = []
    for i, (parent, child) in enumerate(zip(parents, children, strict=True)):
        p, c = str(parent).encode("utf-8"), str(child).encode("utf-8")
        names.append((p, c))
        parts += [(f"sec{i}", "<u4"), (f"nsec{i}", "<u4"), (f"np{i}", "<u4"),
                  (f"p{i}", f"S{len(p)}" if p else "V0"), (f"nc{i}", "<u4"),
                  (f"c{i}", f"S{len(c)}" if c else "V0"), (f"v{i}", "<f8", (7,))]
    rows = np.zeros(K, dtype=np.dtype(parts))
    rows["count"] = F
    sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
    for i, (p, c) in enumerate(names):
        rows[f"sec{i}"], rows[f"nsec{i}"] = sec, nsec
        rows[f"np{i}"], rows[f"nc{i}"] = len(p), len(c)
        if p:
            rows[f"p{i}"] = p
        if c:
            rows[f"c{i}"] = c
        rows[f"v{i}"][:, :3] = tr[:, i]
        rows[f"v{i}"][:, 3:] = rot[:, i]
    buf, w = rows.tobytes(), rows.dtype.itemsize
    return [buf[k:k + w] for k in range(0, K * w, w)]


def stamp(ns: int) -> dict[str, int]:
    """A Foxglove time from integer nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
