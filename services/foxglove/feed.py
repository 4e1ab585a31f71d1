"""The bridge's Zenoh side: its subscriptions and the asker of the queryables, feeding one bounded
queue that the main thread drains (``service.Bridge``).

Zenoh callbacks only decode and queue (``brooks.bus.Inbox``, one per topic, each topic's size
limit and message class enforced); a per-robot message must name the robot of its key, and a
robot must be one the world lists (or one of the first ``MAX_UNLISTED`` before the world is
known). The asker fetches the world, each robot's info and each mapper's snapshot into the same
queue, so the translator runs on one thread only.
"""

from __future__ import annotations

import logging
import queue
import threading

from brooks import bus, messages
from brooks.keys import Keys
from brooks.logs import clip

log = logging.getLogger("brooks.foxglove")

MAX_ROBOTS = 256
"""Robots taken from a WorldInfo (the simulator is measured up to 100)."""
MAX_UNLISTED = 16
"""Robots accepted from messages before the WorldInfo says which exist."""
QUEUE_MAX = 16384
"""Messages waiting for the main thread; more are dropped and counted (it is far faster)."""
TOPICS = (
    ("clock", messages.Clock),
    ("*/truth", messages.Truth),
    ("*/odom", messages.Odom),
    ("*/sonar", messages.Sonar),
    ("*/map/pose", messages.Pose),
    ("*/map/points", messages.MapPoints),
    ("*/map/lines", messages.MapLines),
    ("*/arbiter/status", messages.ArbiterStatus),
)
"""What the bridge subscribes to under ``<ns>/``, with each topic's message class."""


class FoxgloveNode:
    """The bridge's Zenoh side: subscriptions into one bounded queue, and an asker thread that
    fetches the world, each robot's info and each mapper's snapshot into the same queue, so the
    translator runs on one thread only."""

    def __init__(self, session, keys: Keys, retry: float = 0.5, query_timeout: float = 0.5):
        self.session, self.keys = session, keys
        self.retry, self.query_timeout = retry, query_timeout
        self.queue: queue.Queue = queue.Queue(maxsize=QUEUE_MAX)
        self.dropped = 0
        self.robots: set[str] = set()  # the world's, or seen on a key before it was known
        self.listed = False  # the world's robot list is known
        self.unknown = 0  # messages of a robot the world does not list, dropped
        self.epoch: int | None = None  # the newest Clock's run epoch
        self.wake = threading.Event()  # set: the asker asks now
        self.answered: set[str] = set()  # keys whose query has been answered
        self.lock = threading.Lock()
        self.subs, self.inboxes = [], []
        for topic, cls in TOPICS:
            inbox = bus.Inbox(cls, name=f"foxglove {topic}")
            self.inboxes.append(inbox)
            inbox.on_message = self._handler(inbox, topic)
            self.subs.append(session.declare_subscriber(f"{keys.ns}/{topic}", inbox))

    def _handler(self, inbox: bus.Inbox, topic: str):
        """The on_message of one topic: the key must name the message's robot; then queue."""
        ns, suffix = self.keys.ns, topic.removeprefix("*/")
        per_robot = topic.startswith("*/")

        def on_message(key: str, msg) -> None:
            if per_robot:
                if key != f"{ns}/{msg.robot}/{suffix}":
                    inbox.reject(key, f"robot {clip(msg.robot, 80)!r} differs from the key")
                    return
                if not self.admit(msg.robot):
                    return
            else:
                self.new_run(msg.epoch)
            self.put(key, msg)

        return on_message

    def new_run(self, epoch: int) -> None:
        """A Clock of another epoch than the last (a reset, or a new or restarted simulator,
        perhaps of another world): ask the world and the robots' infos again."""
        with self.lock:
            if self.epoch is not None and epoch != self.epoch:
                k = self.keys
                self.answered -= {k.world(), *(k.robot_info(r) for r in self.robots)}
                self.wake.set()
            self.epoch = epoch

    def admit(self, robot: str) -> bool:
        """Is ``robot`` one to bridge: listed by the world, or (before the world is known) one
        of the first ``MAX_UNLISTED`` seen? Others are counted in ``unknown`` and dropped."""
        with self.lock:
            if robot in self.robots:
                return True
            if not self.listed and len(self.robots) < MAX_UNLISTED:
                self.robots.add(robot)
                self.wake.set()  # ask for its info now: its sonar sweeps wait for it
                return True
            self.unknown += 1
            return False

    @property
    def rejected(self) -> int:
        """Messages the inboxes refused (undecodable, oversized, wrong class or key)."""
        return sum(inbox.rejected for inbox in self.inboxes)

    def put(self, key: str, msg) -> None:
        """Queue one message for the main thread, or drop and count it if the queue is full."""
        try:
            self.queue.put_nowait((key, msg))
        except queue.Full:
            self.dropped += 1
            if self.dropped == 1 or self.dropped % 1000 == 0:
                log.warning("foxglove queue full: %d messages dropped", self.dropped)

    def ask_loop(self, stop: threading.Event) -> None:
        """Until ``stop``: ask, every ``retry`` s and at once when a robot is first seen or a
        new run starts, for what has not been answered yet."""
        while not stop.is_set():
            self.poll()
            self.wake.wait(self.retry)
            self.wake.clear()

    def poll(self) -> None:
        """Ask the world (its robot list), then each robot's info and map snapshot, once each."""
        k = self.keys
        world = self._ask(k.world(), messages.WorldInfo)
        if world is not None:
            with self.lock:
                self.robots, self.listed = set(world.robots[:MAX_ROBOTS]), True
        with self.lock:
            robots = sorted(self.robots)
        for r in robots:
            self._ask(k.robot_info(r), messages.RobotInfo)
            self._ask(k.map_snapshot(r), messages.MapSnapshot)

    def _ask(self, key: str, expected: type):
        """Query ``key`` unless answered before; the reply is queued (and returned)."""
        if key in self.answered:
            return None
        msg = bus.fetch(self.session, key, expected, self.query_timeout)
        if msg is not None:
            self.answered.add(key)
            self.put(key, msg)
        return msg

    def close(self) -> None:
        """Undeclare the subscriptions (the session is the caller's to close)."""
        for s in self.subs:
            s.undeclare()
