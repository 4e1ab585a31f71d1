"""Which tick-ordered messages are current: the run-epoch rule every service applies.

The simulator marks each run with an ``epoch`` (new at start, at every reset and when the
simulator restarts) and every message ordered by tick carries it. A ``TickGate`` holds the
epoch and newest tick a service has seen and judges each arriving ``(epoch, tick)``:

- ``NEW``: the first message, or another epoch whose tick is near its start (a reset or a
  restart begins at tick 0): the caller drops its per-run state and starts afresh;
- ``OK``: the current epoch, not implausibly far ahead (at most ``ahead`` ticks past the newest);
  older ticks of the epoch are ``OK`` too, and duplicates are the caller's to spot;
- ``OLD``: another epoch well into its run: a late message from before a reset, or forged;
- ``AHEAD``: the current epoch but too far past the newest tick: a forged or corrupt tick.

A gate that has admitted nothing for ``quiet_s`` seconds takes the next message as ``NEW``
(when its epoch differs) or ``OK``, whatever its tick: so a service that was stopped, lost its
session or was fed a forged epoch finds the running simulation again within ``quiet_s``.
"""

from __future__ import annotations

import time

AHEAD = 50
"""Ticks (5 s of sim time at 10 Hz) a message may run ahead of the newest admitted one. In
order delivery makes the real step 1; a bigger gap only follows a lost session (the quiet rule)."""

FRESH = 50
"""A message of another epoch with a tick at most this starts a new run at once."""

QUIET_S = 1.0
"""s wall: after this long with nothing admitted, the next message is believed."""

NEW, OK, OLD, AHEAD_ = "new", "ok", "old", "ahead"


class TickGate:
    """Judges ``(epoch, tick)`` pairs; see the module docstring. Not thread-safe: call it under
    the caller's lock."""

    def __init__(
        self, ahead: int = AHEAD, fresh: int = FRESH, quiet_s: float = QUIET_S, clock=None
    ):
        self.ahead, self.fresh, self.quiet_s = ahead, fresh, quiet_s
        self.clock = clock or time.monotonic
        self.epoch: int | None = None
        self.tick = -1  # newest admitted tick of ``epoch``
        self.epochs = 0  # epochs started (the first included)
        self.rejected = {OLD: 0, AHEAD_: 0}
        self._last_ok = 0.0

    def admit(self, epoch: int, tick: int) -> str:
        """``NEW``, ``OK``, ``OLD`` or ``AHEAD`` for a message of ``epoch`` at ``tick``."""
        now = self.clock()
        quiet = now - self._last_ok > self.quiet_s
        if epoch != self.epoch:
            if self.epoch is not None and tick > self.fresh and not quiet:
                self.rejected[OLD] += 1
                return OLD
            self.epoch, self.tick, self._last_ok = epoch, tick, now
            self.epochs += 1
            return NEW
        if tick > self.tick + self.ahead and not quiet:
            self.rejected[AHEAD_] += 1
            return AHEAD_
        self.tick = max(self.tick, tick)
        self._last_ok = now
        return OK

    def current(self, epoch: int, tick: int) -> bool:
        """True for ``NEW`` or ``OK``: shorthand where the caller has no per-run state."""
        return self.admit(epoch, tick) in (NEW, OK)
