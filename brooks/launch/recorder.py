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
A tick's status leaves the arbiter after its command, so it may still be on its way when the
run's last Truth is in: ``settle`` waits (bounded) for the status of every recorded step.

``trace_rows`` joins the three records per (robot, step) into the rows of ``OUT/trace.csv``
(``write_trace``; the columns are ``TRACE_COLUMNS`` then two per behaviour, docs/scenarios.md).
"""

from __future__ import annotations

import csv
import logging
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

from brooks.codec import DecodeError, decode
from brooks.messages import ArbiterStatus, Odom, Truth

log = logging.getLogger("brooks.run")

SETTLE_S = 30.0
"""s at most that ``settle`` waits for the last statuses (a busy 2-core machine is slow)."""
QUIET_S = 5.0
"""s without a new status after which ``settle`` stops waiting (the arbiter sends no more)."""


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
        self._decoded: list[tuple[object, int]] = []  # (message or None, segment at arrival)
        self._have: set[tuple[str, int]] = set()  # (robot, step) with a status decoded
        self.settle_s = 0.0  # s the last ``settle`` waited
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
            if seg is not None and msg.epoch == seg.epoch != 0 and msg.tick < seg.first:
                return  # from before this segment: nothing to number it by
            # a tick that goes back in the same epoch is another robot's truth overtaken (several
            # robots, callbacks on several threads), not a new run: only a new epoch is one (a
            # simulator without epochs, epoch 0, is cut where the tick goes back)
            back = msg.epoch == 0 and msg.tick < seg.last if seg is not None else False
            if seg is None or msg.epoch != seg.epoch or back:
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

    def _drain(self) -> None:
        """Decode the raw messages that came since the last call (kept in ``self._decoded``)."""
        end = len(self.raw)
        for cls, data, arrived in self.raw[len(self._decoded) : end]:
            try:
                msg = decode(data, cls)
            except DecodeError as exc:
                log.warning("recorder: rejected a message: %s", exc)
                msg = None
            self._decoded.append((msg, arrived))
            if isinstance(msg, ArbiterStatus):
                step = self.place(msg, arrived)
                if step is not None:
                    self._have.add((msg.robot, step))

    def pending(self) -> list[tuple[str, int]]:
        """(robot, step) of every recorded step 0..last whose ArbiterStatus has not come."""
        self._drain()
        last = min(self.step, self.ticks)
        return [(r, k) for r in self.robots for k in range(last + 1) if (r, k) not in self._have]

    def settle(self, timeout: float = SETTLE_S, quiet: float = QUIET_S) -> list[tuple[str, int]]:
        """Wait for the ArbiterStatus of every recorded step; the (robot, step) still missing.

        The status of a tick leaves the arbiter after its command, so the simulator may be at
        the next tick (and the run over) before it arrives. An arbiter's statuses arrive in
        order, so once every robot's status of the last step is in, a step still missing is a
        gap that will not fill (no command that tick) and the wait ends. Until then it waits
        while statuses keep coming: it stops when none has come for ``quiet`` s (a dead or
        stopped arbiter sends no more), or after ``timeout`` s in all."""
        start = time.monotonic()
        last = min(self.step, self.ticks)
        missing = self.pending()
        since, count, first = start, len(missing), list(missing)
        while any((r, last) in missing for r in self.robots):
            now = time.monotonic()
            if now - start >= timeout or now - since >= quiet:
                break
            time.sleep(0.01)
            missing = self.pending()
            if len(missing) != count:
                since, count = time.monotonic(), len(missing)
        self.settle_s = time.monotonic() - start
        if len(first) > len(missing):
            log.info(
                "recorder: %d statuses were on their way at the end (first %s); %d came in %.3f s",
                len(first), first[0], len(first) - len(missing), self.settle_s,
            )  # fmt: skip
        return missing

    def finish(self) -> None:
        """Decode the recorded odometry and status and file them by (robot, run step)."""
        self._drain()
        tables = {Odom: self.odom, ArbiterStatus: self.status}
        for msg, arrived in self._decoded:
            if msg is None:
                continue
            step = self.place(msg, arrived)
            if step is None:
                self.unplaced += 1
                continue
            if step > self.ticks:
                continue
            table = tables[type(msg)]
            if (msg.robot, step) in table:
                self.duplicates += 1
                continue
            table[(msg.robot, step)] = replace(msg, tick=step)

    def close(self):
        """Drop the recorder's subscribers."""
        for s in self.subs:
            s.undeclare()


TRACE_COLUMNS = (
    "tick", "robot", "x", "y", "theta", "clearance", "collided",
    "odom_x", "odom_y", "odom_theta", "winner", "cmd_v", "cmd_heading", "cmd_rot_vel", "missing",
)  # fmt: skip
"""The fixed columns of trace.csv; then ``NAME.state`` and ``NAME.answered`` per behaviour."""


def trace_rows(rec: Recorder) -> tuple[list[str], list[dict]]:
    """(columns, rows) of the trace: one row per recorded (step, robot) in that order, ground
    truth joined with that step's odometry and arbiter status (None where one did not come)."""
    names = sorted({b.name for s in rec.status.values() for b in s.behaviours})
    columns = list(TRACE_COLUMNS) + [f"{n}.{f}" for n in names for f in ("state", "answered")]
    rows = []
    for t in sorted(rec.truth.values(), key=lambda t: (t.tick, t.robot)):
        o = rec.odom.get((t.robot, t.tick))
        s = rec.status.get((t.robot, t.tick))
        row = dict.fromkeys(columns)
        row.update(tick=t.tick, robot=t.robot, x=t.x, y=t.y, theta=t.theta)
        row.update(clearance=t.clearance, collided=t.collided)
        if o is not None:
            row.update(odom_x=o.x, odom_y=o.y, odom_theta=o.theta)
        if s is not None:
            row.update(winner=s.winner, cmd_v=s.cmd.v, missing=";".join(s.missing))
            row.update(cmd_heading=s.cmd.heading, cmd_rot_vel=s.cmd.rot_vel)
            for b in s.behaviours:
                row[f"{b.name}.state"], row[f"{b.name}.answered"] = b.state, b.answered
        rows.append(row)
    return columns, rows


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    return repr(value) if isinstance(value, float) else str(value)


def write_trace(path: str | Path, columns: list[str], rows: list[dict]) -> None:
    """``rows`` as CSV: floats in full precision (two runs compare byte for byte), booleans
    1/0, an absent value (no odometry or status that step) empty."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow(columns)
        for row in rows:
            out.writerow([_cell(row[c]) for c in columns])
