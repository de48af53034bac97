"""Reads an hhma recording with the reference MCAP reader (mcap 1.6) and
prints what it holds as one JSON line, for tests/record.rs to compare with the
episode summary.

    check_mcap.py FILE complete    # a closed file: summary, channels, counts
    check_mcap.py FILE truncated   # a file whose writer was killed: stream it

Exit code 3 when the mcap package is missing (scripts/setup-python.sh installs it).
"""

import json
import sys
from collections import Counter

try:
    from mcap.reader import make_reader
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
except ImportError as e:
    print(f"missing package: {e}", file=sys.stderr)
    sys.exit(3)


def complete(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {
            c.topic: {
                "schema": summary.schemas[c.schema_id].name if c.schema_id else None,
                "schema_encoding": summary.schemas[c.schema_id].encoding if c.schema_id else None,
                "encoding": c.message_encoding,
            }
            for c in summary.channels.values()
        }
        counts = Counter()
        wire = Counter()
        frames = Counter()
        times = []
        episode = None
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] += 1
            times.append(message.log_time)
            if channel.topic == "/wire":
                key = wire_key(message.data)
                wire[kind(key)] += 1
            elif channel.topic == "/links/frames":
                link, fate = link_frame(message.data)
                frames[f"{link}/{fate}"] += 1
            elif channel.topic == "/episode":
                episode = json.loads(message.data)
        return {
            "channels": channels,
            "counts": counts,
            "wire": wire,
            "frames": frames,
            "first": min(times),
            "last": max(times),
            "statistics": summary.statistics.message_count,
            "episode": episode,
        }


def truncated(path):
    messages, last, error = 0, None, None
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    messages += 1
                    last = record.log_time if last is None else max(last, record.log_time)
        except Exception as e:  # the reader's complaint about the cut-off end
            error = f"{type(e).__name__}: {e}"
    return {"messages": messages, "last": last, "error": error}


def fields(data):
    """The length-delimited fields (wire type 2) of a protobuf message."""
    out, i = {}, 0
    while i < len(data):
        tag, i = varint(data, i)
        number, wire_type = tag >> 3, tag & 7
        if wire_type == 2:
            n, i = varint(data, i)
            out[number] = data[i : i + n]
            i += n
        elif wire_type == 0:
            _, i = varint(data, i)
        elif wire_type == 1:
            i += 8
        elif wire_type == 5:
            i += 4
        else:
            raise ValueError(f"wire type {wire_type}")
    return out


def varint(data, i):
    shift = value = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, i


def wire_key(data):
    return fields(data)[1].decode()


def kind(key):
    # hhma/<run>/link/<link>/tx/<src> -> tx; hhma/<run>/<vehicle>/sensors -> sensors
    parts = key.split("/")
    return parts[4] if parts[2] == "link" else parts[-1]


def link_frame(data):
    f = fields(data)
    return f[1].decode(), f[7].decode()


if __name__ == "__main__":
    path, mode = sys.argv[1], sys.argv[2]
    print(json.dumps(complete(path) if mode == "complete" else truncated(path)))
