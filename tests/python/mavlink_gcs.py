"""A ground station made of pymavlink, for tests/mavlink.rs: listens where
`hhma mavlink --udp` sends, checks what a ground station needs to see, sends
bad input, then a "go to" for one UUV and watches it get there, then hands the
formation back to its planner. Prints one JSON line of what it saw.

    mavlink_gcs.py PORT UUV_SYSID LAT LON ALT [KEY_HEX]

With KEY_HEX (the gateway's --signing-key) it first sends the go-to unsigned,
which must go unanswered, then signs everything with the key.

Exit code 3 when pymavlink is missing (scripts/setup-python.sh installs it).
"""

import json
import math
import os
import sys
import time

from geo import metres

os.environ["MAVLINK20"] = "1"
try:
    from pymavlink import mavutil
except ImportError as e:
    print(f"missing package: {e}", file=sys.stderr)
    sys.exit(3)

TIMEOUT = 60.0


class Gcs:
    def __init__(self, port):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self.heartbeats = {}
        self.positions = {}
        self.attitudes = {}
        self.acks = []

    def pump(self, until, timeout=TIMEOUT):
        """Reads messages until `until()` holds; fails after `timeout` s."""
        end = time.monotonic() + timeout
        while not until():
            if time.monotonic() > end:
                sys.exit(f"timed out; heartbeats {self.heartbeats}, positions {list(self.positions)}")
            m = self.conn.recv_match(blocking=True, timeout=0.5)
            if m is None:
                continue
            sysid = m.get_srcSystem()
            kind = m.get_type()
            if kind == "HEARTBEAT":
                self.heartbeats[sysid] = m.type
            elif kind == "GLOBAL_POSITION_INT":
                self.positions[sysid] = (m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3)
            elif kind == "ATTITUDE":
                self.attitudes[sysid] = m.yaw
            elif kind == "COMMAND_ACK":
                self.acks.append((sysid, m.command, m.result))

    def listen(self, seconds):
        """Reads messages for `seconds`; the acknowledgements heard meanwhile."""
        start, end = len(self.acks), time.monotonic() + seconds
        self.pump(lambda: time.monotonic() > end, timeout=seconds + 1)
        return self.acks[start:]

    def ack(self, sysid, command):
        """The result of the next acknowledgement of `command` from `sysid`."""
        start = len(self.acks)
        found = lambda: any(a[:2] == (sysid, command) for a in self.acks[start:])
        self.pump(found, timeout=10)
        return next(a[2] for a in self.acks[start:] if a[:2] == (sysid, command))

    def reposition(self, sysid, lat, lon, alt):
        m = mavutil.mavlink
        self.conn.mav.command_int_send(
            sysid, 1, m.MAV_FRAME_GLOBAL, m.MAV_CMD_DO_REPOSITION, 0, 0,
            -1, 0, 0, math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)), alt)

    def reposition_long(self, sysid, lat, lon, alt):
        m = mavutil.mavlink
        self.conn.mav.command_long_send(
            sysid, 1, m.MAV_CMD_DO_REPOSITION, 0, -1, 0, 0, math.nan, lat, lon, alt)


def main():
    port, uuv = int(sys.argv[1]), int(sys.argv[2])
    target = tuple(float(x) for x in sys.argv[3:6])
    gcs = Gcs(port)
    m = mavutil.mavlink
    # Every vehicle: a heartbeat, and a position once its formation's summary came.
    gcs.pump(lambda: len(gcs.heartbeats) >= 5 and len(gcs.positions) >= 4 and len(gcs.attitudes) >= 4)
    seen = {
        "heartbeats": {str(k): v for k, v in sorted(gcs.heartbeats.items())},
        "positions": sorted(gcs.positions),
        "attitudes": sorted(gcs.attitudes),
    }

    if len(sys.argv) > 6:
        gcs.reposition(uuv, *target)
        seen["unsigned_acks"] = gcs.listen(2.0)
        gcs.conn.setup_signing(bytes.fromhex(sys.argv[6]), sign_outgoing=True)

    # Bad input: junk bytes, a system that is no vehicle, NaN, out of the region.
    gcs.conn.write(b"\xfd\x09\x00\x00 not a MAVLink frame")
    gcs.reposition(200, *target)
    gcs.reposition_long(uuv, math.nan, target[1], target[2])
    nan = gcs.ack(uuv, m.MAV_CMD_DO_REPOSITION)
    gcs.reposition(uuv, target[0] + 0.5, target[1], target[2])
    far = gcs.ack(uuv, m.MAV_CMD_DO_REPOSITION)
    seen["refused"] = {"nan": nan, "outside": far}

    # The go-to, and the UUV on its way there.
    start = metres(gcs.positions[uuv], target)
    gcs.reposition(uuv, *target)
    seen["go_to"] = gcs.ack(uuv, m.MAV_CMD_DO_REPOSITION)
    gcs.pump(lambda: metres(gcs.positions[uuv], target) < 1.0)
    seen["distance"] = {"start": start, "end": metres(gcs.positions[uuv], target)}

    # Back to the planner.
    gcs.conn.mav.command_long_send(uuv, 1, m.MAV_CMD_DO_PAUSE_CONTINUE, 0, 1, 0, 0, 0, 0, 0, 0)
    seen["resume"] = gcs.ack(uuv, m.MAV_CMD_DO_PAUSE_CONTINUE)
    print(json.dumps(seen))


if __name__ == "__main__":
    main()
