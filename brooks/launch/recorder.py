"""What ``brooks run`` records: ground truth, odometry and arbiter status, numbered by run step.

A **run step** is one sensor tick the simulator published, counted over the whole run. The
simulator's own tick goes back to 0 at every reset (and when a restarted simulator starts), each
time with a new ``epoch`` (docs/protocol.md, "Run epochs"), so ``(robot, tick)`` does not name a
moment of a run that has resets. The recorder cuts the run into **segments**, one per epoch in
the order the simulator ran them: a segment starts when Truth arrives with an epoch other than the
current segment's (or, for a simulator that does not stamp epochs, when the tick goes backwards).
Step = segment base + (tick - the segment's first tick); a segment's base is one past the
previous segment's last step. Without resets step == tick in lock-step (the run starts at tick 0).

Truth is decoded as it comes (its step says when the run is complete and when an event is due);
odometry and status are kept raw on Zenoh's thread with the segment they arrived in, and placed
after the run (``finish``): a message goes to the newest segment, at most one past its arrival's,
whose epoch it carries and whose ticks cover its tick (a status of the old epoch that arrives
just after a reset still lands in the old segment). Messages placed past step N are dropped.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, replace

from brooks.codec import DecodeError, decode
from brooks.messages import ArbiterStatus, Odom, Truth

log = logging.getLogger("brooks.run")


@dataclass
class Segment:
    """The ticks of one epoch as the recorder saw them: first..last, at run steps base..."""

    epoch: int
    first: int
    last: int
    base: int

    def step(self, tick: int) -> int | None:
        """The run step of this epoch's ``tick``; None outside the ticks the segment saw."""
        return self.base + tick - self.first if self.first <= tick <= self.last else None


class Recorder:
    """Collects Truth, Odom and ArbiterStatus of run steps 0..ticks of every robot.

    ``step`` is the newest step seen (-1 before the first); ``watch(k)`` returns an Event set once
    step k has been seen, set on Zenoh's thread as the Truth arrives.
    """

    def __init__(self, session, keys, robots: list[str], ticks: int):
        self.ticks = ticks
        self.robots = robots
        self.truth: dict[tuple[str, int], Truth] = {}  # (robot, step) -> Truth, tick = step
        self.odom: dict[tuple[str, int], Odom] = {}
        self.status: dict[tuple[str, int], ArbiterStatus] = {}
        self.segments: list[Segment] = []
        self.step = -1
        self.done = threading.Event()
        self.received = 0  # Truth samples so far (progress, for the idle check)
        self.duplicates = 0  # a second status or odometry for the same robot and step
        self.unplaced = 0  # odometry or status of no recorded segment (an epoch never seen)
        self.raw: list[tuple[type, bytes, int]] = []  # (type, payload, segment at arrival)
        self.armed = False  # Truth before ``arm`` is not recorded (real time: the sim runs
        # before the stack is ready, and status could lag its subscription's set-up)
        self._watches: list[tuple[int, threading.Event]] = []
        self._lock = threading.Lock()
        self.subs = []
        for r in robots:
            self.subs.append(session.declare_subscriber(keys.truth(r), self._on_truth))
            for key, cls in ((keys.odom(r), Odom), (keys.arbiter_status(r), ArbiterStatus)):
                self.subs.append(session.declare_subscriber(key, self._keeper(cls)))

    def _keeper(self, cls: type):
        raw = self.raw
        return lambda sample: raw.append((cls, sample.payload.to_bytes(), len(self.segments) - 1))

    def arm(self) -> None:
        """Record from the next Truth on (call once the stack is ready)."""
        self.armed = True

    def watch(self, step: int) -> threading.Event:
        """An Event set once run step ``step`` has been recorded (at once if it has)."""
        event = threading.Event()
        with self._lock:
            if self.step >= step:
                event.set()
            else:
                self._watches.append((step, event))
        return event

    def _on_truth(self, sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), Truth)
        except DecodeError as exc:
            log.warning("recorder: rejected a truth message: %s", exc)
            return
        if not self.armed:
            return
        with self._lock:
            self.received += 1
            seg = self.segments[-1] if self.segments else None
            if seg is None or msg.epoch != seg.epoch or msg.tick < seg.last:
                if seg is not None and any(s.epoch == msg.epoch for s in self.segments[:-1]):
                    return  # an earlier epoch's tick, after its run ended: stale
                base = 0 if seg is None else seg.base + seg.last - seg.first + 1
                seg = Segment(msg.epoch, msg.tick, msg.tick, base)
                self.segments.append(seg)
            seg.last = max(seg.last, msg.tick)
            step = seg.base + msg.tick - seg.first
            if step > self.ticks:
                return
            self.truth[(msg.robot, step)] = replace(msg, tick=step)
            if step > self.step:
                self.step = step
                for item in [w for w in self._watches if w[0] <= step]:
                    self._watches.remove(item)
                    item[1].set()
            if all((r, self.ticks) in self.truth for r in self.robots):
                self.done.set()

    def place(self, msg, arrived: int) -> int | None:
        """The run step of an Odom or ArbiterStatus (``arrived``: segment index at arrival)."""
        for i in range(min(arrived + 1, len(self.segments) - 1), -1, -1):
            seg = self.segments[i]
            if seg.epoch == msg.epoch:
                step = seg.step(msg.tick)
                if step is not None:
                    return step
        return None

    def settle(self, timeout: float) -> bool:
        """Wait (up to ``timeout`` s) for every robot's status of the last step recorded.

        The status of a tick leaves the arbiter after that tick's Truth has reached us, so
        ``done`` alone would miss the last one. Only messages that arrived since the call (and
        a few before) are decoded. True once all are in."""
        want = set(self.robots)
        seen = max(0, len(self.raw) - 8 * len(self.robots))
        deadline = time.monotonic() + timeout
        while True:
            end = len(self.raw)
            for cls, data, arrived in self.raw[seen:end]:
                if cls is not ArbiterStatus:
                    continue
                try:
                    msg = decode(data, cls)
                except DecodeError:
                    continue
                if self.place(msg, arrived) == min(self.step, self.ticks):
                    want.discard(msg.robot)
            seen = end
            if not want or time.monotonic() >= deadline:
                return not want
            time.sleep(0.01)

    def finish(self) -> None:
        """Decode the recorded odometry and status and file them by (robot, run step)."""
        tables = {Odom: self.odom, ArbiterStatus: self.status}
        for cls, data, arrived in list(self.raw):
            try:
                msg = decode(data, cls)
            except DecodeError as exc:
                log.warning("recorder: rejected a message: %s", exc)
                continue
            step = self.place(msg, arrived)
            if step is None:
                self.unplaced += 1
                continue
            if step > self.ticks:
                continue
            table = tables[cls]
            if (msg.robot, step) in table:
                self.duplicates += 1
                continue
            table[(msg.robot, step)] = replace(msg, tick=step)

    def close(self):
        """Drop the recorder's subscribers."""
        for s in self.subs:
            s.undeclare()
