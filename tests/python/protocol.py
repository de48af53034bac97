"""A decoder of the hhma wire protocol written from docs/protocol.md alone.

Standard library only. rehearsal/tests/vectors.rs runs it on
docs/protocol-vectors.json: every vector must decode to its value, and every
truncation of it (and the vector with one byte appended) must be refused.
That tests the page, not the Rust code: a layout the page gets wrong fails
here.

Usage: protocol.py VECTORS.json; prints one JSON line
{"decoded": N, "damaged": D, "refused": R}, exits 1 on a wrong decode.
"""

import json
import struct
import sys


class Malformed(Exception):
    """Bytes that are not a message of the expected type."""


class Reader:
    """postcard's primitives over a byte string (docs/protocol.md#postcard)."""

    def __init__(self, data):
        self.data = data
        self.at = 0

    def take(self, n):
        if self.at + n > len(self.data):
            raise Malformed(f"{n} bytes wanted at offset {self.at}, {len(self.data)} in all")
        chunk = self.data[self.at:self.at + n]
        self.at += n
        return chunk

    def varint(self, bits):
        """Unsigned LEB128, at most ceil(bits / 7) bytes, no overflow."""
        value = 0
        for i in range((bits + 6) // 7):
            byte = self.take(1)[0]
            value |= (byte & 0x7F) << (7 * i)
            if not byte & 0x80:
                if value >> bits:
                    raise Malformed(f"varint {value} overflows u{bits}")
                return value
        raise Malformed(f"varint longer than a u{bits}")


# The schema language of docs/protocol.md, one decoding function per type.

def u8(r):
    return r.take(1)[0]


def u32(r):
    return r.varint(32)


def u64(r):
    return r.varint(64)


def f32(r):
    return struct.unpack("<f", r.take(4))[0]


def f64(r):
    return struct.unpack("<d", r.take(8))[0]


def boolean(r):
    b = r.take(1)[0]
    if b > 1:
        raise Malformed(f"bool byte {b}")
    return b == 1


def string(r):
    n = r.varint(64)
    try:
        return r.take(n).decode("utf-8")
    except UnicodeDecodeError as e:
        raise Malformed(f"string is not UTF-8: {e}") from None


def array(item, n):
    return lambda r: [item(r) for _ in range(n)]


def seq(item):
    return lambda r: [item(r) for _ in range(r.varint(64))]


def option(item):
    def read(r):
        tag = r.take(1)[0]
        if tag == 0:
            return None
        if tag == 1:
            return item(r)
        raise Malformed(f"option tag {tag}")
    return read


def struct_of(*fields):
    return lambda r: {name: read(r) for name, read in fields}


def enum(*variants):
    """Variants in index order as (name, payload reader or None for a unit)."""
    def read(r):
        index = r.varint(32)
        if index >= len(variants):
            raise Malformed(f"variant index {index} of {len(variants)}")
        name, payload = variants[index]
        return name if payload is None else {name: payload(r)}
    return read


# The message schemas, in docs/protocol.md's order.

VehicleId = enum(
    ("Uav", None),
    ("Usv", struct_of(("f", u8))),
    ("Uuv", struct_of(("f", u8), ("i", u8))),
)

UuvSensors = struct_of(("pose", array(f64, 5)), ("vel", array(f64, 5)), ("kappa", array(f64, 4)))
UsvSensors = struct_of(
    ("pose", array(f64, 3)), ("vel", array(f64, 3)), ("oracle_target", option(array(f64, 3)))
)
UavSensors = struct_of(("pos", array(f64, 3)), ("heading", f64))

Command = enum(
    ("UuvAccel", array(f64, 5)),
    ("UuvVelocity", struct_of(("vel", array(f64, 3)), ("heading", f64))),
    ("UsvVelocity", array(f64, 2)),
    ("UavVelocity", array(f64, 2)),
    ("Hold", None),
)
Actuators = struct_of(
    ("tick", u64), ("frames_sent", u32), ("command", Command), ("policy_fallbacks", u64)
)

UuvReport = struct_of(
    ("tick", u64), ("pose", array(f32, 5)), ("vel", array(f32, 5)), ("kappa", array(f32, 4))
)
MtpCommand = struct_of(("seq", u32), ("waypoints", seq(array(f32, 3))))
FormationSummary = struct_of(
    ("formation", u8),
    ("tick", u64),
    ("usv", array(f32, 2)),
    ("estimate", array(f32, 4)),
    ("uuvs", seq(array(f32, 3))),
    ("detections", seq(array(f32, 3))),
    ("overridden", boolean),
)
HccSummary = struct_of(("tick", u64), ("formations", seq(FormationSummary)))
OverrideAction = enum(
    ("Estimate", array(f32, 4)),
    ("Mtp", struct_of(("uuv", VehicleId), ("point", array(f32, 3)))),
    ("Clear", None),
)
Override = struct_of(("formation", u8), ("action", OverrideAction))
LinkMsg = enum(
    ("Report", UuvReport),
    ("Mtp", MtpCommand),
    ("Summary", FormationSummary),
    ("Hcc", HccSummary),
    ("Override", Override),
)

Body = enum(
    ("UuvSensors", UuvSensors),
    ("UsvSensors", UsvSensors),
    ("UavSensors", UavSensors),
    ("Actuators", Actuators),
    ("Link", LinkMsg),
)

EpisodeTag = struct_of(("sim", u64), ("episode", u32))
TYPES = {
    "TxTag": struct_of(("agent", u64), ("dst", VehicleId), ("index", u32)),
    "RxTag": struct_of(("episode", EpisodeTag), ("tick", u64), ("index", u32)),
    "SensorsTag": struct_of(("episode", EpisodeTag), ("rx_frames", option(u32))),
    "ActuatorsTag": struct_of(("agent", u64)),
    "Hello": struct_of(("agent", u64), ("scenario", string), ("planner", option(string))),
    "Welcome": struct_of(
        ("agent", u64),
        ("sim", u64),
        ("episode", u32),
        ("tick", u64),
        ("verdict", enum(("Accepted", None), ("Mismatch", string), ("Taken", string))),
    ),
}

MAGIC = b"HM"
VERSION = 3


def envelope(r):
    """`HM`, the version byte, then (tick, sender, body)."""
    header = r.take(3)
    if header[:2] != MAGIC:
        raise Malformed(f"bad magic {header[:2]!r}")
    if header[2] != VERSION:
        raise Malformed(f"wire version {header[2]}, this decoder reads {VERSION}")
    return {"tick": u64(r), "sender": VehicleId(r), "body": Body(r)}


TYPES["Envelope"] = envelope


def decode(type_name, data):
    """One whole message of `type_name`; trailing bytes are an error."""
    r = Reader(data)
    value = TYPES[type_name](r)
    if r.at != len(data):
        raise Malformed(f"{len(data) - r.at} trailing bytes")
    return value


def refused(type_name, data):
    try:
        decode(type_name, data)
    except Malformed:
        return True
    return False


def main():
    with open(sys.argv[1], encoding="utf-8") as f:
        doc = json.load(f)
    if doc["wire_version"] != VERSION:
        sys.exit(f"vectors of wire version {doc['wire_version']}, this decoder reads {VERSION}")
    decoded = damaged = refusals = 0
    for v in doc["vectors"]:
        data = bytes.fromhex(v["hex"])
        got = decode(v["type"], data)
        if got != v["value"]:
            sys.exit(f"{v['name']}: decoded {json.dumps(got)}, the vector says {json.dumps(v['value'])}")
        decoded += 1
        for cut in [data[:n] for n in range(len(data))] + [data + b"\x00"]:
            damaged += 1
            refusals += refused(v["type"], cut)
    print(json.dumps({"decoded": decoded, "damaged": damaged, "refused": refusals}))


if __name__ == "__main__":
    main()
