"""Brooks messages in, Foxglove messages out: the bridge's pure translator.

``Translator.feed(key, msg)`` returns the ``Out`` records one Brooks message becomes, each a
Foxglove topic, a message (a well-known Foxglove schema, or a plain dict sent as JSON) and its
log time. It knows nothing of Zenoh, sockets or files, so the unit tests call it directly.

Time: every log time and every message timestamp is the sim time of the message (``t``, in ns),
so a recording plays back on sim time and the 3D panel finds each tick's transform at the
tick's own timestamp. A message without a time (the world, a robot's info) takes the newest sim
time seen; a snapshot takes ``tick * dt``.

Map points arrive in batches; Foxglove's 3D panel shows the newest message of a point-cloud
topic, so the translator keeps each robot's points and sends the whole cloud, at most once per
``cloud_period`` s of sim time (and at ``flush``), rather than each batch. The cloud outlives a
reset, as the mapper's map does; a batch numbered 0 after others (a mapper that began a new
map) starts it over. Another run's late map messages (``brooks.ticks.TickGate``) are dropped
and counted.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from brooks.services.foxglove import shapes

from brooks import messages as m
from brooks.ticks import NEW, OK, TickGate

CLOUD_PERIOD = 2.0
"""s of sim time between two sends of a robot's whole map cloud (20 ticks at 10 Hz)."""

MAX_MAP_POINTS = 1_000_000
"""Map points kept over all robots (the viewer's bound, 12 MB of cloud); further batches are
dropped and counted (``map_full``)."""

WORLD_TOPICS = {
    "/tf": "FrameTransform",
    "/world/walls": "SceneUpdate",
    "/world/points": "PointCloud",
}
"""The world's topics and their schema: a well-known Foxglove message (``foxglove.messages``
class name)."""

ROBOT_TOPICS = {
    "body": "SceneUpdate",
    "truth": "PoseInFrame",
    "truth/state": "brooks.Truth",
    "odom": "PoseInFrame",
    "sonar": "SceneUpdate",
    "map/pose": "PoseInFrame",
    "map/points": "PointCloud",
    "map/lines": "SceneUpdate",
    "arbiter": "brooks.ArbiterStatus",
}
"""Each robot's topics ``/<robot>/<suffix>`` and their schema: a Foxglove message class name, or
a ``brooks.*`` JSON schema of ``JSON_SCHEMAS`` (a plain JSON message)."""

LATCHED = ("/world/walls", "/world/points", "/body", "/map/points", "/map/lines")
"""Topic endings whose newest message is sent again to each WebSocket client that subscribes
(walls, map and body change rarely or never: a late client would otherwise see nothing)."""

ARBITER_SCHEMA = {
    "title": "brooks.ArbiterStatus",
    "description": "The arbiter's tick: the winner, each behaviour's row, the command (SI units)",
    "type": "object",
    "properties": {
        "robot": {"type": "string"},
        "tick": {"type": "integer"},
        "t": {"type": "number", "description": "sim time, s"},
        "winner": {"type": "string"},
        "missing": {"type": "array", "items": {"type": "string"}},
        "behaviours": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "priority": {"type": "integer"},
                    "state": {"type": "string"},
                    "alive": {"type": "boolean"},
                    "answered": {"type": "boolean"},
                    "active": {"type": "boolean"},
                    "suppressed": {"type": "boolean"},
                    "required": {"type": "boolean"},
                    "report": {
                        "type": "array",
                        "description": "numbers it reported this tick (docs/protocol.md)",
                        "items": {
                            "type": "object",
                            "properties": {"name": {"type": "string"}, "value": {"type": "number"}},
                        },
                    },
                    "winner": {"type": "boolean", "description": "its name is the winner"},
                },
            },
        },
        "cmd": {
            "type": "object",
            "properties": {
                "v": {"type": "number", "description": "m/s"},
                "heading": {"type": ["number", "null"], "description": "rad, change"},
                "rot_vel": {"type": ["number", "null"], "description": "rad/s"},
                "source": {"type": "string"},
            },
        },
        "epoch": {"type": "integer"},
    },
}

TRUTH_SCHEMA = {
    "title": "brooks.Truth",
    "description": "The simulator's ground truth of a robot: pose m/rad, v m/s, w rad/s, "
    "clearance m (body to nearest obstacle), collided",
    "type": "object",
    "properties": {
        name: {"type": kind}
        for name, kind in [
            ("robot", "string"),
            ("tick", "integer"),
            ("t", "number"),
            ("x", "number"),
            ("y", "number"),
            ("theta", "number"),
            ("v", "number"),
            ("w", "number"),
            ("clearance", "number"),
            ("collided", "boolean"),
            ("epoch", "integer"),
        ]
    },
}

JSON_SCHEMAS = {"brooks.ArbiterStatus": ARBITER_SCHEMA, "brooks.Truth": TRUTH_SCHEMA}
"""The JSON topics' schemas by name (jsonschema; Foxglove offers their fields in its panels)."""


@dataclass(frozen=True)
class Out:
    """One Foxglove message: its topic, the message (a foxglove.messages object, or a dict for
    a JSON topic named by ``schema``), its log time in ns of sim time."""

    topic: str
    message: object
    log_time: int
    schema: str | None = None  # a JSON topic's schema name (JSON_SCHEMAS); None: well-known

    @property
    def kind(self) -> str:
        """The topic's schema: the JSON schema's name, or the Foxglove message's class name."""
        return self.schema or type(self.message).__name__

    @property
    def latched(self) -> bool:
        """Is this message sent again to each new WebSocket subscriber of its topic?"""
        return self.topic.endswith(LATCHED)


@dataclass
class Cloud:
    """One robot's map points so far (flat float32 chunks) and when its cloud was last sent."""

    chunks: list = field(default_factory=list)
    seq: int = -1  # newest batch folded in
    sent: float | None = None  # sim time of the last send, s; None: never
    dirty: bool = False  # points arrived since the last send
    lines: bool = False  # lines were sent (starting over sends an empty set)

    def points(self) -> np.ndarray:
        """Every point so far, flat ``[x0, y0, ...]`` (the chunks joined once)."""
        if len(self.chunks) != 1:
            self.chunks = [np.concatenate(self.chunks) if self.chunks else np.empty(0, "<f4")]
        return self.chunks[0]


def topics_of(msg) -> dict[str, str]:
    """The topics (topic -> schema, as ``Out.kind``) that a WorldInfo or a RobotInfo announces,
    declared before their first message so that a client can subscribe before the run starts;
    {} for any other message."""
    if isinstance(msg, m.WorldInfo):  # no obstacle points: no /world/points
        return {t: k for t, k in WORLD_TOPICS.items() if msg.points or t != "/world/points"}
    if isinstance(msg, m.RobotInfo):
        return {f"/{msg.robot}/{suffix}": kind for suffix, kind in ROBOT_TOPICS.items()}
    return {}


_FIELDS: dict[type, tuple[str, ...]] = {}
_SCALARS = (str, float, int, bool, type(None))


def plain(msg):
    """A Brooks message as a JSON-ready dict of its fields, nested ones and lists too
    (``dataclasses.asdict`` deep-copies every value: it was 60 % of the bridge's time)."""
    if type(msg) in _SCALARS:
        return msg
    names = _FIELDS.get(type(msg))
    if names is None:
        if isinstance(msg, list):
            return [plain(v) for v in msg]
        if not dataclasses.is_dataclass(msg):
            return msg
        names = _FIELDS[type(msg)] = tuple(f.name for f in dataclasses.fields(msg))
    return {n: plain(getattr(msg, n)) for n in names}


class Translator:
    """Feeds on Brooks messages, returns Foxglove ``Out`` records; see the module docstring.

    ``counts`` tells what was dropped: ``sonar_no_info`` (a sonar before its robot's info, whose
    transducer poses it needs), ``map_old`` (another epoch's late map message), ``map_dup`` (a
    batch the cloud already holds), ``map_full`` (a batch beyond ``MAX_MAP_POINTS``),
    ``ignored`` (a message it has no use for). ``clock`` is the wall clock of the epoch gates
    (tests pass their own)."""

    def __init__(self, cloud_period: float = CLOUD_PERIOD, clock=None):
        self.cloud_period = cloud_period
        self.clock = clock
        self.now = 0.0  # s, the newest sim time seen
        self.dt = 0.1  # s, the control period (WorldInfo's, once known)
        self.world: m.WorldInfo | None = None
        self.infos: dict[str, m.RobotInfo] = {}
        self.sonar_poses: dict[str, list] = {}  # robot -> its transducers' poses
        self.clouds: dict[str, Cloud] = {}
        self.gates: dict[str, TickGate] = {}
        self.counts: Counter = Counter()
        self.points = 0  # map points held over all robots

    def feed(self, key: str, msg) -> list[Out]:
        """The Foxglove messages ``msg`` (received on ``key``) becomes; [] for none."""
        handler = getattr(self, f"_on_{type(msg).__name__}", None)
        if handler is None:
            self.counts["ignored"] += 1
            return []
        t = getattr(msg, "t", None)
        if t is not None:
            self.now = t
        return handler(msg)

    def _on_Clock(self, msg: m.Clock) -> list[Out]:
        return []

    def _on_WorldInfo(self, msg: m.WorldInfo) -> list[Out]:
        self.world, self.dt = msg, msg.dt
        ns = shapes.nanos(self.now)
        out = [Out("/world/walls", shapes.walls_update(self.now, msg.walls), ns)]
        if msg.points:
            out.append(Out("/world/points", shapes.cloud(self.now, msg.points, 0.0), ns))
        return out

    def _on_RobotInfo(self, msg: m.RobotInfo) -> list[Out]:
        self.infos[msg.robot] = msg
        self.sonar_poses[msg.robot] = shapes.sonar_poses(
            msg.sonar_x, msg.sonar_y, msg.sonar_heading
        )
        body = shapes.body_update(self.now, msg.robot, msg.radius)
        return [Out(f"/{msg.robot}/body", body, shapes.nanos(self.now))]

    def _on_Truth(self, msg: m.Truth) -> list[Out]:
        r, ns = msg.robot, shapes.nanos(msg.t)
        tf = shapes.transform(msg.t, shapes.base_link(r), msg.x, msg.y, msg.theta)
        return [
            Out("/tf", tf, ns),
            Out(f"/{r}/truth", shapes.pose_in_frame(msg.t, msg.x, msg.y, msg.theta), ns),
            Out(f"/{r}/truth/state", plain(msg), ns, "brooks.Truth"),
        ]

    def _on_Odom(self, msg: m.Odom) -> list[Out]:
        pif = shapes.pose_in_frame(msg.t, msg.x, msg.y, msg.theta)
        return [Out(f"/{msg.robot}/odom", pif, shapes.nanos(msg.t))]

    def _on_Pose(self, msg: m.Pose) -> list[Out]:
        r, ns = msg.robot, shapes.nanos(msg.t)
        tf = shapes.transform(msg.t, shapes.dead_reckoned(r), msg.x, msg.y, msg.theta)
        pif = shapes.pose_in_frame(msg.t, msg.x, msg.y, msg.theta)
        return [Out("/tf", tf, ns), Out(f"/{r}/map/pose", pif, ns)]

    def _on_Sonar(self, msg: m.Sonar) -> list[Out]:
        poses = self.sonar_poses.get(msg.robot)
        if poses is None:
            self.counts["sonar_no_info"] += 1
            return []
        scene = shapes.sonar_update(msg.t, msg.robot, msg.ranges, msg.max_range, poses)
        return [Out(f"/{msg.robot}/sonar", scene, shapes.nanos(msg.t))]

    def _on_ArbiterStatus(self, msg: m.ArbiterStatus) -> list[Out]:
        row = plain(msg)
        for b in row["behaviours"]:  # so a table of the rows shows who won
            b["winner"] = b["name"] == msg.winner
        return [Out(f"/{msg.robot}/arbiter", row, shapes.nanos(msg.t), "brooks.ArbiterStatus")]

    def _cloud(self, robot: str, epoch: int, tick: int) -> Cloud | None:
        """The robot's cloud for a map message of ``(epoch, tick)``; None (counted) for a late
        message of another run. The map outlives a reset, as the mapper's does."""
        gate = self.gates.setdefault(robot, TickGate(clock=self.clock))
        if gate.admit(epoch, tick) not in (NEW, OK):
            self.counts["map_old"] += 1
            return None
        return self.clouds.setdefault(robot, Cloud())

    def _start_over(self, robot: str, cloud: Cloud) -> list[Out]:
        """The mapper began a new map (batch 0 after later ones): forget the points, and
        clear the lines if some were shown."""
        self.points -= sum(len(c) for c in cloud.chunks) // 2
        self.clouds[robot] = Cloud()
        if not cloud.lines:
            return []
        clear = shapes.map_lines_update(self.now, robot, [])
        return [Out(f"/{robot}/map/lines", clear, shapes.nanos(self.now))]

    def _on_MapPoints(self, msg: m.MapPoints) -> list[Out]:
        cloud, out = self._cloud(msg.robot, msg.epoch, msg.tick), []
        if cloud is None:
            return out
        if msg.seq == 0 and cloud.seq > 0:
            out = self._start_over(msg.robot, cloud)
            cloud = self.clouds[msg.robot]
        if msg.seq <= cloud.seq:
            self.counts["map_dup"] += 1
            return out
        cloud.seq = msg.seq
        if msg.xy and self.points + len(msg.xy) // 2 > MAX_MAP_POINTS:
            self.counts["map_full"] += 1
        elif msg.xy:
            self.points += len(msg.xy) // 2
            cloud.chunks.append(np.asarray(msg.xy, dtype="<f4"))
            cloud.dirty = True
        if cloud.dirty and (cloud.sent is None or msg.t - cloud.sent >= self.cloud_period):
            out.append(self._send_cloud(msg.robot, cloud, msg.t))
        return out

    def _send_cloud(self, robot: str, cloud: Cloud, t: float) -> Out:
        cloud.sent, cloud.dirty = t, False
        return Out(f"/{robot}/map/points", shapes.cloud(t, cloud.points()), shapes.nanos(t))

    def _on_MapLines(self, msg: m.MapLines) -> list[Out]:
        cloud = self._cloud(msg.robot, msg.epoch, msg.tick)
        if cloud is None:
            return []
        cloud.lines = True
        scene = shapes.map_lines_update(msg.t, msg.robot, msg.lines)
        return [Out(f"/{msg.robot}/map/lines", scene, shapes.nanos(msg.t))]

    def _on_MapSnapshot(self, msg: m.MapSnapshot) -> list[Out]:
        """A late joiner's map: replaces the cloud unless the cloud already holds as much."""
        t = msg.tick * self.dt
        cloud = self._cloud(msg.robot, msg.epoch, msg.tick)
        if cloud is None or msg.seq <= cloud.seq:
            return []
        held = sum(len(c) for c in cloud.chunks) // 2
        if self.points - held + len(msg.xy) // 2 > MAX_MAP_POINTS:
            self.counts["map_full"] += 1
            return []
        self.points += len(msg.xy) // 2 - held
        cloud.chunks, cloud.seq = [np.asarray(msg.xy, dtype="<f4")], msg.seq
        out = [self._send_cloud(msg.robot, cloud, t)] if msg.xy else []
        if msg.lines:
            cloud.lines = True
            scene = shapes.map_lines_update(t, msg.robot, msg.lines)
            out.append(Out(f"/{msg.robot}/map/lines", scene, shapes.nanos(t)))
        return out

    def flush(self) -> list[Out]:
        """Every robot's cloud that gained points since its last send, sent now (at close, so
        a recording ends with the whole map)."""
        return [
            self._send_cloud(robot, cloud, self.now)
            for robot, cloud in self.clouds.items()
            if cloud.dirty
        ]
