"""The FMUs' GUIDs: name-based on SHA-256, labelled as what they are (RFC 9562 version 8)."""

from __future__ import annotations

import hashlib
import uuid

from fmus.build import _guid, guid_from_digest


def test_the_guid_is_a_version_8_uuid_of_the_sha256_of_its_parts():
    guid = _guid("model description", "sources")
    assert guid.startswith("{") and guid.endswith("}")
    u = uuid.UUID(guid[1:-1])
    assert u.version == 8 and u.variant == uuid.RFC_4122
    digest = hashlib.sha256(hashlib.sha256(b"model description").digest()
                            + hashlib.sha256(b"sources").digest()).digest()[:16]
    # every bit but the 4 version and 2 variant bits is the digest's
    mask = ~((0xF << 76) | (0x3 << 62)) & ((1 << 128) - 1)
    assert u.int & mask == int.from_bytes(digest, "big") & mask


def test_the_guid_follows_its_parts():
    assert _guid("a", "b") == _guid("a", "b")
    assert len({_guid("a", "b"), _guid("b", "a"), _guid("ab"), _guid("a", "c")}) == 4


def test_the_system_fmus_guid_is_written_by_the_same_function():
    from fmus.system import container

    members = [("modelDescription.xml", b"<x/>"), ("binaries/a.so", b"\x00")]
    h = hashlib.sha256(b"fxsmc.system-fmu/2\0")
    for name, data in sorted(members):
        h.update(hashlib.sha256(name.encode()).digest())
        h.update(hashlib.sha256(data).digest())
    assert container.content_guid(members) == guid_from_digest(h.digest())
    assert uuid.UUID(container.content_guid(members)[1:-1]).version == 8
