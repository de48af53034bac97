"""Where a planner's search time goes: before and after the first detection.

    .venv/bin/python scripts/time-split.py DIR [DIR ...]

Each DIR holds the recordings of `hhma eval --record DIR` (one MCAP file per
episode). Per DIR, over the episodes that found the target, it prints the
mean (and median) time to the first sonar detection of any UUV
(`/sonar/detections`) and from it to the find (`/episode`'s time). A
planner that detects as early as another but finds later loses its time in
homing in; one that detects later, in the search before it.
"""

import glob
import json
import statistics
import sys

from mcap.reader import make_reader


def split(path):
    """(first detection, search time) of one recording, or None if not found."""
    first, result = None, None
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(
            topics=["/sonar/detections", "/episode"]
        ):
            if channel.topic == "/sonar/detections" and first is None:
                first = message.log_time / 1e9
            elif channel.topic == "/episode":
                result = json.loads(message.data)
    if result is None:
        raise SystemExit(f"error: {path}: no /episode summary (a recording cut short?)")
    if not result["success"]:
        return None
    time = result["time"]
    return (time if first is None else first), time


def main(dirs):
    if not dirs:
        raise SystemExit(__doc__)
    for d in dirs:
        files = sorted(glob.glob(f"{d}/*.mcap"))
        if not files:
            raise SystemExit(f"error: {d}: no .mcap files (expected `hhma eval --record {d}`)")
        found = [s for s in map(split, files) if s is not None]
        if not found:
            print(f"{d}: 0 of {len(files)} episodes found the target")
            continue
        detect = [f for f, _ in found]
        after = [t - f for f, t in found]
        total = [t for _, t in found]
        print(
            f"{d}: {len(found)} of {len(files)} found; search {statistics.mean(total):.1f} s; "
            f"first detection {statistics.mean(detect):.1f} s (median {statistics.median(detect):.1f}); "
            f"detection to find {statistics.mean(after):.1f} s (median {statistics.median(after):.1f})"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
