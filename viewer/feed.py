"""The dashboard's Zenoh side: subscribe to the stack, ask its queryables, feed a StackState.

Zenoh callbacks only decode, check and queue (one ``brooks.bus.Inbox`` per topic, so each
topic's own size limit and message type apply before anything is parsed); the queue is bounded,
and a message that finds it full is dropped and counted. One worker thread folds queued messages
into the ``StackState``. Requests (world, robot info, map snapshots) run on a second thread
with short timeouts, never on Zenoh's threads and never on the worker, so a missing simulator
cannot hold up the live data. The supervisors' tables are not asked for (the viewer's role may
not query ``<ns>/supervisor/*`` on a locked stack): each host's supervisor puts its table on
``<ns>/services/<host>`` every second, the feed subscribes to them all, and a host's table
older than ``SERVICES_STALE`` s is dropped.
"""

from __future__ import annotations

import logging
import queue
import threading

import zenoh
from brooks.viewer.state import StackState

from brooks import bus, messages
from brooks.keys import Keys
from brooks.logs import clip

log = logging.getLogger("brooks.viewer")

QUEUE_MAX = 4096
"""Messages waiting for the worker; more are dropped (the worker is far faster than the sim)."""
SERVICES_STALE = 3.0
"""s after which a host's table is dropped: its supervisor puts one every second, so three
missed tables in a row mean that supervisor is gone (or cut off)."""


class ViewerNode:
    """The dashboard's Zenoh adapter: subscribes to the stack (the supervisors' tables too),
    feeds a StackState, and fetches world, robot info and snapshots.

    Requests are retried every ``retry`` s until answered, so the dashboard can join a stack at
    any time; tables older than ``services_stale`` s are dropped at the same pace.
    """

    TOPICS = (
        ("clock", messages.Clock),
        ("*/truth", messages.Truth),
        ("*/sonar", messages.Sonar),
        ("*/map/pose", messages.Pose),
        ("*/map/points", messages.MapPoints),
        ("*/map/lines", messages.MapLines),
        ("*/arbiter/status", messages.ArbiterStatus),
        ("services/*", messages.SupervisorReply),
    )

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        state: StackState,
        retry: float = 1.0,
        query_timeout: float = 0.5,
        services_stale: float = SERVICES_STALE,
        queue_max: int = QUEUE_MAX,
    ):
        self.session, self.keys, self.state = session, keys, state
        self.retry, self.query_timeout = retry, query_timeout
        self.services_stale = services_stale
        self.queue: queue.Queue = queue.Queue(maxsize=queue_max)
        self.dropped = 0  # messages that found the queue full
        self.inboxes = {}
        self.subs = []
        for topic, cls in self.TOPICS:
            inbox = bus.Inbox(cls, name=f"viewer {topic}")
            inbox.on_message = self._handler(inbox, topic)
            self.inboxes[topic] = inbox
            self.subs.append(session.declare_subscriber(f"{keys.ns}/{topic}", inbox))

    def _handler(self, inbox: bus.Inbox, topic: str):
        """The on_message of one topic's inbox: check the key names the message's robot, queue."""
        ns, suffix = self.keys.ns, topic.removeprefix("*/")
        per_robot = topic.startswith("*/")

        def on_message(key: str, msg) -> None:
            if per_robot and key != f"{ns}/{msg.robot}/{suffix}":
                inbox.reject(key, f"robot {clip(msg.robot, 80)!r} differs from the key")
                return
            try:
                self.queue.put_nowait((key, msg))
            except queue.Full:
                self.dropped += 1
                if self.dropped == 1 or self.dropped % 1000 == 0:
                    log.warning("viewer queue full: %d messages dropped", self.dropped)

        return on_message

    def run(self, stop: threading.Event) -> None:
        """Apply queued messages until ``stop``; the asker thread polls the queryables."""
        asker = threading.Thread(
            target=self._ask_loop, args=(stop,), name="viewer-ask", daemon=True
        )
        asker.start()
        while not stop.is_set():
            try:
                key, msg = self.queue.get(timeout=0.05)
            except queue.Empty:
                continue
            self.state.apply(key, msg)
        asker.join(5.0)

    def _ask_loop(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.poll()
            self.state.expire_services(self.services_stale)
            stop.wait(self.retry)

    def poll(self) -> None:
        """Ask for what is still missing: the world, each robot's info, map snapshots."""
        st = self.state
        with st.lock:
            need_world = st.world is None or st.world_stale
            need_info = [n for n, r in st.robots.items() if r.info is None]
            need_snap = [n for n, r in st.robots.items() if r.needs_snapshot]
        if need_world:
            self._ask(self.keys.world(), messages.WorldInfo)
        for name in need_info:
            self._ask(self.keys.robot_info(name), messages.RobotInfo)
        for name in need_snap:
            self._ask(self.keys.map_snapshot(name), messages.MapSnapshot)

    def _ask(self, key: str, expected: type) -> None:
        msg = bus.fetch(self.session, key, expected, self.query_timeout, self._bad_reply)
        if msg is not None:
            self.state.apply(key, msg)

    def _bad_reply(self, _key: str) -> None:
        with self.state.lock:
            self.state.counts["bad_reply"] += 1

    def close(self) -> None:
        """Undeclare the subscriptions (the session is the caller's to close)."""
        for s in self.subs:
            s.undeclare()
