"""Every Zenoh key expression Brooks uses, in one place (docs/protocol.md describes each).

Keys live under a namespace (default ``brooks``) so parallel tests and fleets never collide,
and per-robot keys under the robot id: ``<ns>/<robot>/sonar``.
"""

from __future__ import annotations

import re

from brooks.logs import clip

DEFAULT_NAMESPACE = "brooks"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def is_chunk(text: str) -> bool:
    """Is ``text`` a safe single key chunk: letters, digits, ``_.-``, at most 64 characters?"""
    return len(text) <= 64 and _CHUNK.match(text) is not None


def check_chunk(text: str, what: str) -> str:
    """Return ``text`` if it is a safe single key chunk (letters, digits, ``_.-``), else raise."""
    if not is_chunk(text or ""):
        raise ValueError(
            f"{what} {clip(repr(text), 80)}: use letters, digits, '_', '.' or '-' only, "
            "at most 64 characters"
        )
    return text


def check_namespace(ns: str) -> str:
    """A namespace is one or more chunks separated by '/'."""
    for part in (ns or "").split("/"):
        check_chunk(part, "namespace part")
    return ns


class Keys:
    """Key expressions under one namespace."""

    def __init__(self, namespace: str = DEFAULT_NAMESPACE):
        self.ns = check_namespace(namespace)

    # per robot, published by the simulator
    def sonar(self, robot: str) -> str:
        """Published (simulator) each tick: the robot's Sonar."""
        return f"{self.ns}/{robot}/sonar"

    def odom(self, robot: str) -> str:
        """Published (simulator) each tick: the robot's Odom."""
        return f"{self.ns}/{robot}/odom"

    def truth(self, robot: str) -> str:
        """Published (simulator) each tick: the robot's Truth (ground truth)."""
        return f"{self.ns}/{robot}/truth"

    def robot_info(self, robot: str) -> str:
        """Queryable (simulator): the robot's RobotInfo."""
        return f"{self.ns}/{robot}/info"

    # per robot, control
    def cmd(self, robot: str) -> str:
        """Published (arbiter): the robot's Command; the simulator takes ``<ns>/*/cmd``."""
        return f"{self.ns}/{robot}/cmd"

    def desire(self, robot: str, name: str) -> str:
        """Published (behaviour ``name``): its Desire for this tick."""
        return f"{self.ns}/{robot}/desire/{name}"

    def desires(self, robot: str) -> str:
        """Every behaviour's desire key of the robot (the arbiter subscribes)."""
        return f"{self.ns}/{robot}/desire/*"

    def arbiter_status(self, robot: str) -> str:
        """Published (arbiter) each tick: its ArbiterStatus."""
        return f"{self.ns}/{robot}/arbiter/status"

    # per robot, mapping
    def map_pose(self, robot: str) -> str:
        """Published (mapper): the robot's corrected Pose."""
        return f"{self.ns}/{robot}/map/pose"

    def map_points(self, robot: str) -> str:
        """Published (mapper): new MapPoints."""
        return f"{self.ns}/{robot}/map/points"

    def map_lines(self, robot: str) -> str:
        """Published (mapper): MapLines fitted so far."""
        return f"{self.ns}/{robot}/map/lines"

    def map_snapshot(self, robot: str) -> str:
        """Queryable (mapper): the whole map so far, for late joiners."""
        return f"{self.ns}/{robot}/map/snapshot"

    # global
    def world(self) -> str:
        """Queryable (simulator): WorldInfo."""
        return f"{self.ns}/world"

    def clock(self) -> str:
        """Published (simulator) each tick and on pause or resume: the Clock."""
        return f"{self.ns}/clock"

    def sim_control(self) -> str:
        """Queryable (simulator): pause, resume, reset, teleport, status."""
        return f"{self.ns}/sim/control"

    def supervisor(self, host: str = "*") -> str:
        """Queryable (each host's supervisor): list, kill, start, restart, swap, down; the
        default ``*`` asks every host's."""
        return f"{self.ns}/supervisor/{host}"

    def services(self, host: str = "*") -> str:
        """Published (each host's supervisor) every second: its service table, for readers
        that may not query the supervisors (the dashboard); ``*``: every host's."""
        return f"{self.ns}/services/{host}"

    # liveliness tokens
    def alive(self, process: str) -> str:
        """Every process holds one: ``<ns>/alive/<process name>``."""
        return f"{self.ns}/alive/{process}"

    def alive_all(self) -> str:
        """Every process's liveliness token."""
        return f"{self.ns}/alive/*"

    def alive_behaviour(self, robot: str, name: str) -> str:
        """Held by a behaviour runner; the arbiter waits only for live behaviours."""
        return f"{self.ns}/{robot}/alive/behaviour/{name}"

    def alive_behaviours(self, robot: str) -> str:
        """Every live behaviour of the robot (the arbiter watches these)."""
        return f"{self.ns}/{robot}/alive/behaviour/*"

    def alive_controller(self, robot: str, name: str) -> str:
        """Held by whatever commands a robot (the arbiter); in lock-step the simulator waits
        for a command from every robot that has one."""
        return f"{self.ns}/{robot}/alive/controller/{name}"

    def alive_controllers(self, robot: str) -> str:
        """Every live controller of the robot (the lock-step simulator watches)."""
        return f"{self.ns}/{robot}/alive/controller/*"


def last_chunk(key: str) -> str:
    """The final chunk of a key: the behaviour name of a desire key, for example."""
    return str(key).rsplit("/", 1)[-1]
