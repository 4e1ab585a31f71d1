"""The top-down 3D scene, in metres on the z = 0 plane: walls, robots, sonar, trail and the map.

``Scene.update(snap)`` is called by the render loop (at most ``--rate`` Hz) and sends only what
changed: a robot is a moved frame, sonar rays are 16 segments, the map grows by append-only
point-cloud chunks, thinned and styled by density (``brooks.viewer.maplayer``), and wall lines
are re-sent only when the mapper's list changes. The true walls are drawn on top (3 px, blue),
so the learned map never hides them. Each layer is a frame node whose visibility the panel
toggles ("true walls", "map points", "map lines" among them).
"""

from __future__ import annotations

import math
import time

import numpy as np
import viser
from brooks.viewer.maplayer import LINES as LINES  # re-exported: tests count its pixels
from brooks.viewer.maplayer import POINTS as POINTS
from brooks.viewer.maplayer import MapLayer, segments
from brooks.viewer.robot import fading_trail
from brooks.viewer.state import Snapshot

WALL = (0, 90, 255)
WALL_PX = 3.0
"""True wall width, screen px (readable at any zoom and on big maps)."""
WALL_Z = 0.05
"""m: above the map's points and lines, so the true walls stay visible under the map."""
ROBOT = (255, 120, 0)
POSE = (0, 200, 220)
TRAIL = (255, 190, 120)
NEAR, FAR = np.array([230, 30, 30]), np.array([60, 180, 60])
"""Sonar ray colours at zero range and at max range (linear in between)."""

LAYERS = ("grid", "true walls", "robots", "pose", "trail", "sonar", "map points", "map lines")
"""The panel's layer checkboxes, in order."""
NODE = {"true walls": "walls", "map points": "points", "map lines": "lines"}
"""Scene-graph root of a layer whose label is not its node name."""
FOV = math.radians(35.0)
"""Vertical field of view of the top-down camera, rad (small, so the view is nearly flat)."""
TRAIL_PERIOD = 1.0
"""s (wall) between trail re-sends: the whole trail is at most ~14 kB, so at most that per s."""
FOLLOW_HEIGHT = 8.0
"""m, camera height when following a robot (about 5 m of floor across)."""


def wxyz_z(theta: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``theta`` rad about +z."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def circle(radius: float, n: int = 24) -> np.ndarray:
    """A circle of ``n`` segments around the origin plus a heading stroke along +x."""
    a = np.linspace(0, 2 * math.pi, n + 1)
    pts = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros_like(a)], axis=1)
    ring = np.stack([pts[:-1], pts[1:]], axis=1)
    nose = np.array([[[0, 0, 0], [radius * 1.3, 0, 0]]])
    return np.concatenate([ring, nose]).astype(np.float32)


def ray_colours(ranges: list[float], max_range: float) -> np.ndarray:
    """(N, 2, 3) uint8: red near, green far, per ray."""
    f = np.clip(np.asarray(ranges, dtype=np.float64) / max(max_range, 1e-6), 0.0, 1.0)
    rgb = (NEAR[None, :] * (1 - f[:, None]) + FAR[None, :] * f[:, None]).astype(np.uint8)
    return np.repeat(rgb[:, None, :], 2, axis=1)


def view_height(walls: list[float], fov: float = FOV) -> tuple[float, float, float]:
    """Camera (cx, cy, height) in m that fits every wall in view."""
    if not walls:
        return 0.0, 0.0, 15.0
    a = np.asarray(walls).reshape(-1, 2)
    lo, hi = a.min(axis=0), a.max(axis=0)
    cx, cy = (lo + hi) / 2
    half = max(hi - lo) / 2 + 0.5
    # Aim a little right of the centre: the side panel covers the right of the canvas.
    return float(cx + 0.3 * half), float(cy), float(half / math.tan(fov / 2) * 1.05)


class RobotNodes:
    """The scene nodes of one robot."""

    def __init__(self, scene: viser.SceneApi, robot: str, radius: float):
        self.robot = robot
        self.body = scene.add_frame(f"/robots/{robot}", show_axes=False)
        scene.add_line_segments(f"/robots/{robot}/body", circle(radius), ROBOT, thickness=0.05)
        scene.add_label(f"/robots/{robot}/label", robot, position=(0.0, 0.0, 0.1))
        self.pose = scene.add_frame(f"/pose/{robot}", show_axes=False, visible=False)
        scene.add_line_segments(
            f"/pose/{robot}/ring", circle(radius * 0.8, 16), POSE, thickness=0.03
        )
        self.trail = None
        self.trail_key = None  # (length, last point) of the trail drawn
        self.trail_sent = -math.inf  # time.monotonic() of the last trail send
        self.sonar = None
        self.sonar_tick = -1

    def remove(self) -> None:
        """Take every node of this robot out of the scene (its map is the MapLayer's)."""
        for node in (self.body, self.pose, self.trail, self.sonar):
            if node is not None:
                node.remove()


class Scene:
    """Owns the scene graph and pushes changes from StackState snapshots into it."""

    def __init__(self, server: viser.ViserServer, point_size: float = 0.03):
        self.server = server
        self.scene = server.scene
        self.point_size = point_size  # m, the largest map point (denser maps draw smaller)
        self.scene.set_up_direction("+z")
        self.layers = {
            name: self.scene.add_frame(f"/{NODE.get(name, name)}", show_axes=False)
            for name in LAYERS
        }
        self.map = MapLayer(self.scene, point_size)
        self._grid(-20.0, -20.0, 20.0, 20.0)
        self.robots: dict[str, RobotNodes] = {}
        self.world_name = None
        self.walls: list[float] = []

    @property
    def chunks_sent(self) -> int:
        """Map point chunks sent so far, over all robots and epochs."""
        return self.map.chunks_sent

    def set_visible(self, layer: str, visible: bool) -> None:
        """Show or hide one of the ``LAYERS`` (the panel's layer checkboxes)."""
        self.layers[layer].visible = visible

    def camera_target(self) -> tuple[float, float, float]:
        """(x, y, height) m of a top-down camera that sees all the walls."""
        return view_height(self.walls)

    def update(self, snap: Snapshot, now: float | None = None) -> None:
        """Bring the scene up to date with ``snap`` (called from the render loop only; ``now``
        is time.monotonic() unless a test gives it)."""
        now = time.monotonic() if now is None else now
        with self.server.atomic():
            if snap.world is not None and snap.world.name != self.world_name:
                self._walls(snap.world)
            for name in [n for n in self.robots if n not in snap.robots]:
                self.robots.pop(name).remove()  # the world no longer lists it
                self.map.remove(name)
            for name, r in snap.robots.items():
                nodes = self.robots.get(name)
                if nodes is None:
                    radius = r.info.radius if r.info is not None else 0.34
                    nodes = self.robots[name] = RobotNodes(self.scene, name, radius)
                self._robot(nodes, r)
                self.map.update(name, r, now)

    def _grid(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """A 1 m grid (5 m sections) on whole metres covering [x0, x1] x [y0, y1] plus 2 m."""
        x0, y0 = math.floor(x0) - 2, math.floor(y0) - 2
        x1, y1 = math.ceil(x1) + 2, math.ceil(y1) + 2
        self.scene.add_grid(
            "/grid/g",
            width=float(x1 - x0),
            height=float(y1 - y0),
            cell_size=1.0,
            section_size=5.0,
            plane="xy",
            position=((x0 + x1) / 2, (y0 + y1) / 2, -0.01),
        )

    def _walls(self, world) -> None:
        self.world_name = world.name
        self.walls = list(world.walls)
        self.map.set_world(world.walls or world.points)
        if world.walls:
            a = np.asarray(world.walls).reshape(-1, 2)
            self._grid(*a.min(axis=0), *a.max(axis=0))
            self.scene.add_line_segments(
                "/walls/w",
                segments(world.walls, WALL_Z),
                WALL,
                thickness=WALL_PX,
                thickness_units="screen",
            )
        if world.points:
            pts = np.asarray(world.points, dtype=np.float32).reshape(-1, 2)
            xyz = np.concatenate([pts, np.full((len(pts), 1), WALL_Z, np.float32)], axis=1)
            self.scene.add_point_cloud(
                "/walls/p",
                xyz,
                WALL,
                point_size=0.04,
                point_shape="circle",
                point_shading="flat",
                precision="float32",
            )

    def _robot(self, nodes: RobotNodes, r) -> None:
        name = nodes.robot
        if r.truth is not None:
            nodes.body.position = (r.truth.x, r.truth.y, 0.02)
            nodes.body.wxyz = wxyz_z(r.truth.theta)
        if r.pose is not None:
            nodes.pose.visible = True
            nodes.pose.position = (r.pose.x, r.pose.y, 0.03)
            nodes.pose.wxyz = wxyz_z(r.pose.theta)
        now = time.monotonic()
        if (
            len(r.trail) >= 2
            and (len(r.trail), r.trail[-1]) != nodes.trail_key
            and now - nodes.trail_sent >= TRAIL_PERIOD
        ):
            nodes.trail_sent = now
            seg, colours = fading_trail(r.trail)  # the last TRAIL_S s, fading with age
            if nodes.trail is None:
                nodes.trail = self.scene.add_line_segments(
                    f"/trail/{name}", seg, colours, thickness=0.04
                )
            else:
                nodes.trail.points = seg
                nodes.trail.colors = colours
            nodes.trail_key = (len(r.trail), r.trail[-1])
        if (
            r.sonar is not None
            and r.info is not None
            and r.sonar.tick != nodes.sonar_tick
            and len(r.info.sonar_x) == len(r.sonar.ranges)
        ):
            nodes.sonar_tick = r.sonar.tick
            sx, sy, sh = (
                np.asarray(v) for v in (r.info.sonar_x, r.info.sonar_y, r.info.sonar_heading)
            )
            rng = np.asarray(r.sonar.ranges)
            start = np.stack([sx, sy, np.full_like(sx, 0.01)], axis=1)
            end = np.stack(
                [sx + rng * np.cos(sh), sy + rng * np.sin(sh), np.full_like(sx, 0.01)], axis=1
            )
            seg = np.stack([start, end], axis=1).astype(np.float32)
            colours = ray_colours(r.sonar.ranges, r.sonar.max_range)
            if nodes.sonar is None:
                nodes.sonar = self.scene.add_line_segments(
                    f"/sonar/{name}", seg, colours, thickness=0.015
                )
            else:
                nodes.sonar.points = seg
                nodes.sonar.colors = colours
            if r.truth is not None:
                nodes.sonar.position = (r.truth.x, r.truth.y, 0.0)
                nodes.sonar.wxyz = wxyz_z(r.truth.theta)
