#!/usr/bin/env python3
"""Write a small sample MCAP of a marine search, for the screenshot pipeline.

Stand-in for a real hhma recording until the Rust recorder lands. It uses the
Foxglove SDK (PyPI `foxglove-sdk==0.30.3`), which writes the foxglove.*
schemas as protobuf, as the Rust `foxglove` crate does.

Contents (60 s at 10 Hz, log times from 2025-01-01T00:00:00Z):
  /scene         foxglove.SceneUpdate     3 UUVs (cubes, frame-locked to their
                 (10 Hz)                  frames) and a USV on the surface (cylinder)
  /scene/paths   foxglove.SceneUpdate     the UUVs' paths so far (line strips)
                 (1 Hz)
  /scene/static  foxglove.SceneUpdate     search region (200x200x200 m box) and
                 (once, at t=0)           target (sphere)
  /tf            foxglove.FrameTransforms world -> uuv1, uuv2, uuv3, usv
  /target/pose   foxglove.PoseInFrame     the target in world
  /uuvN/fix      foxglove.LocationFix     each UUV's position as lat/lon
  /usv/fix       foxglove.LocationFix     the USV's

A viewer that seeks (as the screenshot script does) shows, per topic, only the
last message at or before that time: whatever must stay visible is either
re-sent in every message of its topic or alone on a topic of its own, as here.

Usage:  python make_sample.py OUT.mcap
"""

import math
import os
import sys

import foxglove
from foxglove.channels import (
    FrameTransformsChannel,
    LocationFixChannel,
    PoseInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Duration,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    LocationFix,
    Point3,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

T0_NS = 1_735_689_600 * 1_000_000_000  # 2025-01-01T00:00:00Z
DURATION_S = 60.0
RATE_HZ = 10
REGION = 200.0  # m, the box's side; the box spans x,y in [-100,100], z in [-200,0]
TARGET = (40.0, -30.0, -150.0)
ORIGIN_LAT, ORIGIN_LON = 43.0, 5.0  # where world (0,0) is, for the LocationFix channels
WORLD = "world"

IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)


def stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def pose(x=0.0, y=0.0, z=0.0, q=IDENTITY) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=q)


def yaw_quat(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def uuv_position(i: int, t: float):
    """Lawnmower-ish sweeps, one lane per UUV, at different depths."""
    lane_y = -60.0 + 60.0 * i
    depth = -60.0 - 40.0 * i
    x = -90.0 + 3.0 * t  # 3 m/s along x
    y = lane_y + 15.0 * math.sin(t / 6.0 + i)
    z = depth + 5.0 * math.sin(t / 10.0)
    return x, y, z


def usv_position(t: float):
    return -50.0 + 1.5 * t, 80.0 - 1.0 * t, 0.0


def to_latlon(x: float, y: float):
    lat = ORIGIN_LAT + y / 111_320.0
    lon = ORIGIN_LON + x / (111_320.0 * math.cos(math.radians(ORIGIN_LAT)))
    return lat, lon


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    out = sys.argv[1]

    writer = foxglove.open_mcap(out, allow_overwrite=True)
    scene = SceneUpdateChannel("/scene")
    scene_paths = SceneUpdateChannel("/scene/paths")
    scene_static = SceneUpdateChannel("/scene/static")
    tf = FrameTransformsChannel("/tf")
    target_pose = PoseInFrameChannel("/target/pose")
    fixes = {name: LocationFixChannel(f"/{name}/fix") for name in ("uuv1", "uuv2", "uuv3", "usv")}

    colors = [
        Color(r=1.0, g=0.8, b=0.1, a=1.0),
        Color(r=0.2, g=0.9, b=0.4, a=1.0),
        Color(r=0.3, g=0.6, b=1.0, a=1.0),
    ]
    paths = [[] for _ in range(3)]
    steps = int(DURATION_S * RATE_HZ) + 1
    for k in range(steps):
        t = k / RATE_HZ
        ns = T0_NS + int(round(t * 1e9))
        ts = stamp(ns)

        # Transforms world -> each vehicle.
        transforms = []
        positions = {}
        for i in range(3):
            x, y, z = uuv_position(i, t)
            x2, y2, _ = uuv_position(i, t + 0.1)
            positions[f"uuv{i + 1}"] = (x, y, z, math.atan2(y2 - y, x2 - x))
            paths[i].append(Point3(x=x, y=y, z=z))
        ux, uy, uz = usv_position(t)
        positions["usv"] = (ux, uy, uz, math.atan2(-1.0, 1.5))
        for name, (x, y, z, yaw) in positions.items():
            transforms.append(
                FrameTransform(
                    timestamp=ts,
                    parent_frame_id=WORLD,
                    child_frame_id=name,
                    translation=Vector3(x=x, y=y, z=z),
                    rotation=yaw_quat(yaw),
                )
            )
        tf.log(FrameTransforms(transforms=transforms), log_time=ns)

        entities = []
        static = []
        path_entities = []
        if k == 0:
            # Static things: published once, lifetime 0 = stay until replaced.
            static.append(
                SceneEntity(
                    timestamp=ts,
                    frame_id=WORLD,
                    id="search_region",
                    cubes=[
                        CubePrimitive(
                            pose=pose(0.0, 0.0, -REGION / 2),
                            size=Vector3(x=REGION, y=REGION, z=REGION),
                            color=Color(r=0.1, g=0.5, b=0.9, a=0.12),
                        )
                    ],
                    lines=[
                        LinePrimitive(
                            type=LinePrimitiveLineType.LineLoop,
                            pose=pose(0.0, 0.0, 0.0),
                            thickness=2.0,
                            scale_invariant=True,
                            points=[
                                Point3(x=-100.0, y=-100.0, z=0.0),
                                Point3(x=100.0, y=-100.0, z=0.0),
                                Point3(x=100.0, y=100.0, z=0.0),
                                Point3(x=-100.0, y=100.0, z=0.0),
                            ],
                            color=Color(r=0.6, g=0.8, b=1.0, a=1.0),
                        )
                    ],
                )
            )
            static.append(
                SceneEntity(
                    timestamp=ts,
                    frame_id=WORLD,
                    id="target",
                    spheres=[
                        SpherePrimitive(
                            pose=pose(*TARGET),
                            size=Vector3(x=12.0, y=12.0, z=12.0),
                            color=Color(r=1.0, g=0.15, b=0.15, a=1.0),
                        )
                    ],
                    texts=[
                        TextPrimitive(
                            pose=pose(TARGET[0], TARGET[1], TARGET[2] + 14.0),
                            billboard=True,
                            font_size=14.0,
                            scale_invariant=True,
                            color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
                            text="target",
                        )
                    ],
                )
            )
        for i in range(3):
            name = f"uuv{i + 1}"
            entities.append(
                SceneEntity(
                    timestamp=ts,
                    frame_id=name,
                    id=name,
                    frame_locked=True,
                    cubes=[
                        CubePrimitive(
                            pose=pose(),
                            size=Vector3(x=10.0, y=4.0, z=4.0),
                            color=colors[i],
                        )
                    ],
                    texts=[
                        TextPrimitive(
                            pose=pose(0.0, 0.0, 8.0),
                            billboard=True,
                            font_size=12.0,
                            scale_invariant=True,
                            color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
                            text=name,
                        )
                    ],
                )
            )
            # The path so far, re-sent every second on its own topic (points in world).
            if k % RATE_HZ == 0 or k == steps - 1:
                path_entities.append(
                    SceneEntity(
                        timestamp=ts,
                        frame_id=WORLD,
                        id=f"{name}_path",
                        lines=[
                            LinePrimitive(
                                type=LinePrimitiveLineType.LineStrip,
                                pose=pose(),
                                thickness=2.0,
                                scale_invariant=True,
                                points=list(paths[i]),
                                color=colors[i],
                            )
                        ],
                    )
                )
        entities.append(
            SceneEntity(
                timestamp=ts,
                frame_id="usv",
                id="usv",
                frame_locked=True,
                lifetime=Duration(sec=0, nsec=0),
                cylinders=[
                    CylinderPrimitive(
                        pose=pose(),
                        size=Vector3(x=14.0, y=6.0, z=3.0),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=Color(r=0.95, g=0.95, b=0.95, a=1.0),
                    )
                ],
            )
        )
        scene.log(SceneUpdate(entities=entities), log_time=ns)
        if path_entities:
            scene_paths.log(SceneUpdate(entities=path_entities), log_time=ns)
        if static:
            scene_static.log(SceneUpdate(entities=static), log_time=ns)

        if k % RATE_HZ == 0:
            target_pose.log(
                PoseInFrame(timestamp=ts, frame_id=WORLD, pose=pose(*TARGET)), log_time=ns
            )
        for name, (x, y, z, _) in positions.items():
            lat, lon = to_latlon(x, y)
            fixes[name].log(
                LocationFix(
                    timestamp=ts,
                    frame_id=name,
                    latitude=lat,
                    longitude=lon,
                    altitude=z,
                    position_covariance=[0.0] * 9,
                ),
                log_time=ns,
            )

    writer.close()
    size = os.path.getsize(out)
    print(
        f"make_sample: wrote {out} ({size} bytes): {steps} steps over {DURATION_S:.0f} s "
        f"at {RATE_HZ} Hz from 2025-01-01T00:00:00Z; topics /scene /scene/paths /scene/static (foxglove.SceneUpdate), "
        "/tf (foxglove.FrameTransforms), /target/pose (foxglove.PoseInFrame), "
        "/uuv1/fix /uuv2/fix /uuv3/fix /usv/fix (foxglove.LocationFix)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
