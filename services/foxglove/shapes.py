"""Foxglove well-known messages built from Brooks' geometry: walls and lines, point clouds,
poses, transforms, the robot's body and its sonar arrows.

Pure functions, no state and no transport. Units are SI (m, rad, s); frames follow REP-103 (x
forward, y left, z up), the world frame is the map's (``WORLD``) and each robot's body frame is
``<robot>/base_link``. Everything lies in the z = 0 plane, each layer a few mm above the last so
that a top-down view shows every one of them.
"""

from __future__ import annotations

import math

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    FrameTransform,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

WORLD = "world"
"""The world frame: the map's, metres."""

WALL_COLOR = Color(r=0.55, g=0.55, b=0.6, a=1.0)
LINE_COLOR = Color(r=1.0, g=0.55, b=0.0, a=1.0)  # extracted wall lines: orange over grey walls
ECHO_COLOR = Color(r=0.9, g=0.1, b=0.1, a=0.9)  # a sonar that heard an echo
QUIET_COLOR = Color(r=0.6, g=0.6, b=0.6, a=0.25)  # a sonar that heard none (range == max_range)
BODY_COLOR = Color(r=0.2, g=0.45, b=0.9, a=0.6)

WALL_Z, POINT_Z, LINE_Z, SONAR_Z = 0.0, 0.005, 0.01, 0.02  # m, the layers' heights
WALL_THICKNESS, LINE_THICKNESS = 0.03, 0.04  # m
BODY_HEIGHT = 0.1  # m, the drawn cylinder's height (a top view shows only its disc)


def base_link(robot: str) -> str:
    """A robot's body frame, placed by its true pose."""
    return f"{robot}/base_link"


def dead_reckoned(robot: str) -> str:
    """The frame placed by a robot's mapper pose (dead reckoning from encoder ticks)."""
    return f"{robot}/dead_reckoned"


def nanos(t: float) -> int:
    """Sim time ``t`` s as integer nanoseconds (never negative)."""
    return max(0, round(t * 1e9))


def stamp(t: float) -> Timestamp:
    """Sim time ``t`` s as a Foxglove timestamp."""
    sec, nsec = divmod(nanos(t), 1_000_000_000)
    return Timestamp(sec, nsec)


def yaw(theta: float) -> Quaternion:
    """The rotation by ``theta`` rad about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def pose(x: float, y: float, theta: float = 0.0, z: float = 0.0) -> Pose:
    """A planar pose: position (x, y, z) m, heading ``theta`` rad."""
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=yaw(theta))


def pose_in_frame(t: float, x: float, y: float, theta: float, frame: str = WORLD) -> PoseInFrame:
    """A robot's pose at sim time ``t`` in ``frame`` (the 3D panel draws it as an arrow)."""
    return PoseInFrame(timestamp=stamp(t), frame_id=frame, pose=pose(x, y, theta))


def transform(t: float, child: str, x: float, y: float, theta: float) -> FrameTransform:
    """The transform placing frame ``child`` at (x, y, theta) in the world at sim time ``t``."""
    return FrameTransform(
        timestamp=stamp(t),
        parent_frame_id=WORLD,
        child_frame_id=child,
        translation=Vector3(x=x, y=y, z=0.0),
        rotation=yaw(theta),
    )


def segments(flat, z: float, thickness: float, color: Color) -> LinePrimitive:
    """Line segments from flat ``[x1, y1, x2, y2, ...]`` m, drawn as one line list at height z."""
    pts = [
        Point3(x=float(flat[i]), y=float(flat[i + 1]), z=z)
        for i in range(0, len(flat) - len(flat) % 4, 2)
    ]
    return LinePrimitive(
        type=LinePrimitiveLineType.LineList,
        pose=pose(0.0, 0.0),
        thickness=thickness,
        points=pts,
        color=color,
    )


def lines_update(t: float, entity: str, flat, z: float, thickness: float, color: Color):
    """A SceneUpdate that replaces entity ``entity`` (world frame) with the segments ``flat``."""
    entity_ = SceneEntity(
        timestamp=stamp(t),
        frame_id=WORLD,
        id=entity,
        lines=[segments(flat, z, thickness, color)],
    )
    return SceneUpdate(entities=[entity_])


def walls_update(t: float, walls) -> SceneUpdate:
    """The world's walls (flat segments, m) as the SceneUpdate entity ``walls``."""
    return lines_update(t, "walls", walls, WALL_Z, WALL_THICKNESS, WALL_COLOR)


def map_lines_update(t: float, robot: str, lines) -> SceneUpdate:
    """A mapper's extracted wall lines (all so far) as the entity ``<robot>/map/lines``."""
    return lines_update(t, f"{robot}/map/lines", lines, LINE_Z, LINE_THICKNESS, LINE_COLOR)


XYZ_FIELDS = [
    PackedElementField(name=name, offset=4 * i, type=PackedElementFieldNumericType.Float32)
    for i, name in enumerate("xyz")
]
"""A point cloud's layout: x, y, z as little-endian float32, 12 bytes per point."""


def cloud(t: float, xy, z: float = POINT_Z, frame: str = WORLD) -> PointCloud:
    """Points from flat ``[x0, y0, x1, y1, ...]`` m as a PointCloud at height ``z``."""
    pts = np.asarray(xy, dtype="<f4").reshape(-1, 2)
    packed = np.empty((len(pts), 3), dtype="<f4")
    packed[:, :2] = pts
    packed[:, 2] = z
    return PointCloud(
        timestamp=stamp(t),
        frame_id=frame,
        pose=pose(0.0, 0.0),
        point_stride=12,
        fields=XYZ_FIELDS,
        data=packed.tobytes(),
    )


def body_update(t: float, robot: str, radius: float) -> SceneUpdate:
    """The robot's body: a disc of ``radius`` m with a heading arrow, locked to its base_link
    (so it follows every transform without being sent again)."""
    entity = SceneEntity(
        timestamp=stamp(t),
        frame_id=base_link(robot),
        id=f"{robot}/body",
        frame_locked=True,
        cylinders=[
            CylinderPrimitive(
                pose=pose(0.0, 0.0, z=BODY_HEIGHT / 2.0),
                size=Vector3(x=2 * radius, y=2 * radius, z=BODY_HEIGHT),
                bottom_scale=1.0,
                top_scale=1.0,
                color=BODY_COLOR,
            )
        ],
        arrows=[arrow(0.0, 0.0, 0.0, radius, BODY_HEIGHT + 0.01, Color(r=1, g=1, b=1, a=1))],
    )
    return SceneUpdate(entities=[entity])


def arrow(x: float, y: float, heading: float, length: float, z: float, color: Color):
    """An arrow from (x, y, z) along ``heading`` rad, ``length`` m long in all (head included)."""
    return arrow_at(pose(x, y, heading, z), length, color)


def arrow_at(where: Pose, length: float, color: Color) -> ArrowPrimitive:
    """An arrow at pose ``where``, ``length`` m long in all (head included)."""
    head = min(0.06, 0.5 * length)
    return ArrowPrimitive(
        pose=where,
        shaft_length=max(length - head, 0.0),
        shaft_diameter=0.01,
        head_length=head,
        head_diameter=0.035,
        color=color,
    )


def sonar_poses(sx, sy, sh) -> list[Pose]:
    """Each transducer's face (``sx``, ``sy`` m, facing ``sh`` rad, the RobotInfo poses) in the
    robot's base_link, at the sonar layer's height: made once per robot, not per sweep."""
    return [pose(x, y, h, SONAR_Z) for x, y, h in zip(sx, sy, sh, strict=False)]


def sonar_update(t: float, robot: str, ranges, max_range: float, poses: list[Pose]) -> SceneUpdate:
    """One arrow per transducer in the robot's base_link, from its face (``poses``, from
    ``sonar_poses``) out to its range, m; red for an echo, faint grey at ``max_range`` for none."""
    arrows = [
        arrow_at(p, r, QUIET_COLOR if r >= max_range else ECHO_COLOR)
        for r, p in zip(ranges, poses, strict=False)
    ]
    entity = SceneEntity(
        timestamp=stamp(t), frame_id=base_link(robot), id=f"{robot}/sonar", arrows=arrows
    )
    return SceneUpdate(entities=[entity])
