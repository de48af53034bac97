"""A ground station made of MAVSDK-Python (its wheel ships libmavsdk), for
tests/mavlink.rs: connects where `hhma mavlink --udp` sends, lists the
systems, reads one UUV's telemetry, sends it a go-to with MAVSDK's own
`goto_location` and watches the telemetry until it is there. Prints one JSON
line of what it saw.

    mavsdk_gcs.py PORT UUV_SYSID LAT LON ALT

Exit code 3 when mavsdk is missing (scripts/setup-python.sh installs it).
"""

import json
import math
import sys
import time

from geo import metres

try:
    from mavsdk import Configuration, Mavsdk
    from mavsdk.component_type import ComponentType
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry
except ImportError as e:
    print(f"missing package: {e}", file=sys.stderr)
    sys.exit(3)

TIMEOUT = 60.0


def distance(p, target):
    """Metres from a MAVSDK position to (lat, lon, alt)."""
    return metres((p.latitude_deg, p.longitude_deg, p.absolute_altitude_m), target)


def wait(what, until):
    end = time.monotonic() + TIMEOUT
    while not until():
        if time.monotonic() > end:
            sys.exit(f"timed out waiting for {what}")
        time.sleep(0.05)


def main():
    port, uuv = int(sys.argv[1]), int(sys.argv[2])
    target = tuple(float(x) for x in sys.argv[3:6])
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    wait("five systems", lambda: mavsdk.system_count() >= 5)
    systems = {s.get_system_id(): s for s in mavsdk.get_systems()}
    seen = {"systems": {str(k): s.vehicle_type().name for k, s in sorted(systems.items())}}
    telemetry = Telemetry(systems[uuv])
    wait("a position", lambda: not math.isnan(telemetry.position().latitude_deg))
    seen["start"] = distance(telemetry.position(), target)
    seen["goto"] = Action(systems[uuv]).goto_location(*target, math.nan).name
    wait("the go-to point", lambda: distance(telemetry.position(), target) < 1.0)
    seen["end"] = distance(telemetry.position(), target)
    print(json.dumps(seen))


if __name__ == "__main__":
    main()
