"""Which odometry the mapper integrates: dead reckoning of one run at a time, fed only
increments it can believe (docs/mapper.md, "What the mapper refuses").

``RunReckoner.feed(odom)`` takes the odometry of the current run (the caller's ``TickGate`` has
judged the epoch) and returns None when it was integrated, or ``(kind, reason)`` when it was
refused:

- ``duplicate``: the newest tick again;
- ``stale``: older than the newest. ``RESYNC`` stale messages in a row with rising ticks mean the
  newest was the lie (a far-ahead tick believed after a quiet spell, such as a paused simulation):
  dead reckoning goes back to before that jump and follows the run again (``went_back``);
- ``implausible``: a wheel increment beyond ``WheelLimit`` for the tick gap, or one that would
  take the pose out of the world's extent (a long gap allows a long way). ``RESYNC`` of them
  in a row that agree with one another (the encoders really jumped) re-anchor the encoders at
  their new reading; the pose does not move.

The first odometry of a run resumes that run if it was left before (an epoch that comes back,
after a forged one came between), else starts at the robot's start pose (a run's start), else
(joined a running simulation) at the odometry's own pose if it is finite and in the world.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict

from brooks.services.mapper.deadreckon import DeadReckoner

from brooks.messages import Odom
from brooks.ticks import AHEAD, FRESH

log = logging.getLogger("brooks.mapper")

STASH = 4
"""Runs whose dead reckoning is kept after they end, in case their epoch comes back."""

RESYNC = 3
"""Consecutive refused odometry messages, agreeing with one another, that are then followed."""

_said: dict[str, int] = {}


def warn(what: str, fmt: str, *args) -> None:
    """Log a warning of kind ``what``: the first ten, then every hundredth (forged input can make
    any of these happen at message rate)."""
    n = _said[what] = _said.get(what, 0) + 1
    if n <= 10 or n % 100 == 0:
        log.warning(f"{fmt} (#%d)", *args, n)


class RunReckoner:
    """Dead reckoning that refuses what cannot be true; ``dr.pose`` is the pose."""

    def __init__(self, info, wheels, extent=None, midpoint: bool = False):
        self.info, self.wheels, self.extent = info, wheels, extent
        self.dr = DeadReckoner.from_info(info, midpoint)
        self.epoch = 0
        self.tick = -1  # newest integrated tick of this run; -1: not started
        self.resyncs = 0  # jumps followed (re-anchored encoders or a tick that went back)
        self.went_back = False  # the last feed went back in ticks (the caller prunes)
        self._stash: OrderedDict = OrderedDict()  # epoch -> (tick, x, y, theta, encoders)
        self._suspect = None  # (tick, left, right, count): implausible odometry that agrees
        self._stale = (-1, 0)  # (tick, count): stale odometry in a row, ticks rising
        self._before = None  # (tick, x, y, theta, encoders) before the last gap > AHEAD

    def _state(self):
        d = self.dr
        return (self.tick, d.x, d.y, d.theta, d._last)

    def end_run(self) -> None:
        """A new epoch: keep this run's state in case it comes back, and wait for a start."""
        if self.tick >= 0:
            self._stash[self.epoch] = self._state()
            self._stash.move_to_end(self.epoch)
            while len(self._stash) > STASH:
                self._stash.popitem(last=False)
        self.tick, self._suspect, self._before, self._stale = -1, None, None, (-1, 0)

    def feed(self, odom: Odom) -> tuple[str, str] | None:
        """Integrate ``odom`` (None) or say why not (``(kind, reason)``)."""
        self.went_back = False
        if self.tick < 0:
            self._start(odom)
        elif odom.tick == self.tick:
            return "duplicate", f"odometry tick {odom.tick} seen already"
        elif odom.tick < self.tick:
            if not self._behind(odom):
                return "stale", f"odometry tick {odom.tick}, newest {self.tick}"
        else:
            refusal = self._step(odom)
            if refusal is not None:
                return refusal
        self.epoch, self.tick = odom.epoch, odom.tick
        return None

    def _start(self, odom: Odom) -> None:
        s, i = self._stash.pop(odom.epoch, None), self.info
        if s is not None and odom.tick > s[0]:
            d_left, d_right = odom.left_ticks - s[4][0], odom.right_ticks - s[4][1]
            if self.wheels.plausible(d_left, d_right, odom.tick - s[0]):
                warn("resumed", "epoch %d back at tick %d: resumed", odom.epoch, odom.tick)
                self.dr.reset(s[1], s[2], s[3], *s[4])
                self.dr.update(odom.left_ticks, odom.right_ticks)
                return
        pose = (odom.x, odom.y, odom.theta)
        if (
            odom.tick <= FRESH
            or not all(map(math.isfinite, pose))
            or (self.extent is not None and pose[:2] not in self.extent)
        ):
            pose = (i.start_x, i.start_y, i.start_theta)
            if odom.tick > FRESH:
                warn("joined", "joined at tick %d with an odd odometry pose: start pose", odom.tick)
        else:
            warn("joined", "joined at tick %d: dead reckoning from the odometry pose", odom.tick)
        self.dr.reset(*pose, odom.left_ticks, odom.right_ticks)

    def _step(self, odom: Odom) -> tuple[str, str] | None:
        last, gap = self.dr._last, odom.tick - self.tick
        d_left, d_right = odom.left_ticks - last[0], odom.right_ticks - last[1]
        if self.wheels.plausible(d_left, d_right, gap):
            before = self._state()
            self.dr.update(odom.left_ticks, odom.right_ticks)
            if self.extent is None or self.dr.pose[:2] in self.extent:
                self._suspect, self._stale = None, (-1, 0)
                if gap > AHEAD:  # only after a quiet spell: kept in case the tick lied
                    self._before = before
                return None
            self.dr.reset(*before[1:4], *before[4])  # a long gap cannot take it out of the world
        s, count = self._suspect, 1
        if s is not None and odom.tick > s[0]:
            agrees = self.wheels.plausible(
                odom.left_ticks - s[1], odom.right_ticks - s[2], odom.tick - s[0]
            )
            count = s[3] + 1 if agrees else 1
        if count >= RESYNC:
            self.resyncs += 1
            self._suspect = None
            warn("jump", "odometry jumped and stayed: encoders re-anchored at tick %d", odom.tick)
            self.dr.reset(*self.dr.pose, odom.left_ticks, odom.right_ticks)
            return None
        self._suspect = (odom.tick, odom.left_ticks, odom.right_ticks, count)
        why = (
            f"wheel jump of {d_left}/{d_right} ticks over {gap} ticks "
            f"(limit {self.wheels.metres(gap):.3f} m, or out of the world)"
        )
        return "implausible", why

    def _behind(self, odom: Odom) -> bool:
        tick, count = self._stale
        self._stale = (odom.tick, count + 1 if odom.tick > tick else 1)
        if self._stale[1] < RESYNC:
            return False
        warn(
            "behind",
            "odometry keeps coming from tick %d, behind the newest %d: following it",
            odom.tick,
            self.tick,
        )
        self.resyncs += 1
        self.went_back = True
        b, self._before, self._stale = self._before, None, (-1, 0)
        if b is not None and b[0] < odom.tick:
            self.dr.reset(*b[1:4], *b[4])
            d_left, d_right = odom.left_ticks - b[4][0], odom.right_ticks - b[4][1]
            if self.wheels.plausible(d_left, d_right, odom.tick - b[0]):
                self.dr.update(odom.left_ticks, odom.right_ticks)
                return True
        self.dr.reset(*self.dr.pose, odom.left_ticks, odom.right_ticks)
        return True
