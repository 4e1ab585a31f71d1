"""The arbiter's per-tick bookkeeping, without Zenoh: which ticks are open, which desires count.

Feed an ``Arbiter`` the sonar ticks (``on_sonar``) and the desires (``on_desire``) and ask what
is due (``due``); each due tick comes back as a ``Verdict``: its command and the means to build
its status. ``now`` arguments are wall-clock seconds (``time.monotonic()``); ``live`` is the set
of behaviour names whose liveliness tokens are up.

The rules, and why:

- Runs: the sonar passes a ``brooks.ticks.TickGate``. A new epoch (first sonar, reset,
  restarted simulator) drops the open ticks, the desires and what was resolved, so the new run's
  tick 0 is answered at once (the old rule "drop every tick at or below the newest" froze
  control after a reset until the new clock passed the old one). Desires count only with the
  current epoch; one of another epoch near its start is kept (one per name) in case the sonar of
  that new run is still on its way.
- A tick is resolved once: when every live behaviour has answered it, at its deadline, or as
  soon as a newer tick arrives (its moment has passed). Duplicates of the last ``DONE`` ticks
  are ignored; nothing keeps a high-water mark that a forged far-future tick could push up.
- Names: the key's last chunk is the name that counts, not ``Desire.name``. It must pass
  ``brooks.keys.is_chunk`` (letters, digits, ``_.-``, at most 64 characters), and at most
  ``MAX_BEHAVIOURS`` names are tracked per robot; others are refused (``refusal`` says why, the
  service counts it). A name neither live nor heard for ``FORGET_S`` is forgotten.
- Required behaviours (``require``): when one is not live, or live but has not answered tick k
  when k is resolved, the command for k is a stop (v = 0, rot_vel = 0) and the status lists it
  in ``missing``. A live behaviour that misses the deadline is counted in ``late`` and shown
  ``alive`` but not ``answered`` in that tick's status: a stalled process is noticed within one
  deadline (real time dt/2, lock-step 1 s wall), not only when its lease lapses (2 s).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

from brooks.services.arbiter.resolver import Resolution, resolve

from brooks.codec import DecodeError
from brooks.keys import is_chunk
from brooks.logs import clip
from brooks.messages import ArbiterStatus, BehaviourStatus, Command, Desire
from brooks.ticks import AHEAD, FRESH, NEW, OK, TickGate

log = logging.getLogger("brooks.arbiter")

MAX_BEHAVIOURS = 32
"""Behaviour names tracked per robot (live or heard); a desire from one more is refused."""

FORGET_S = 10.0
"""s wall: a name neither live nor heard for this long leaves the status."""

LEAD = 2
"""Ticks a desire may be ahead of the newest sonar (it can overtake the sonar by one hop)."""

DONE = 128
"""Resolved ticks remembered, to spot duplicates."""


@dataclass
class Verdict:
    """One resolved tick: its command, and what its status is built from.

    The status is built on demand (``status()``), after the command has left: nothing waits
    for it, so it stays off the control loop's critical path.
    """

    cmd: Command  # carries the robot, tick, sim time and epoch
    res: Resolution
    got: dict[str, Desire]  # the desires that counted
    live: frozenset[str]
    seen: dict[str, tuple[int, str]]  # name -> (priority, state) last heard
    missing: list[str] = field(default_factory=list)  # required, not answered: cmd is a stop
    required: tuple[str, ...] = ()

    def status(self) -> ArbiterStatus:
        """The tick's ArbiterStatus; never raises (a bad row is left out and logged)."""
        rows = []
        for name in sorted(self.live | set(self.seen) | set(self.required)):
            try:
                rows.append(self._row(name))
            except Exception as exc:  # names are checked on the way in; this is a last guard
                log.warning("status row %s left out: %s", clip(name), clip(exc))
        cmd = self.cmd
        return ArbiterStatus(
            robot=cmd.robot,
            tick=cmd.tick,
            t=cmd.t,
            winner="" if self.missing else self.res.winner,
            behaviours=rows,
            cmd=cmd,
            epoch=cmd.epoch,
            missing=list(self.missing),
        )

    def _row(self, name: str) -> BehaviourStatus:
        prio, state = self.seen.get(name, (0, ""))
        d = self.got.get(name)
        return BehaviourStatus(
            name=name,
            priority=d.priority if d else prio,
            state=d.state if d else state,
            alive=name in self.live,
            answered=d is not None,
            active=name in self.res.active,
            suppressed=name in self.res.suppressed,
            required=name in self.required,
            report=d.report if d else [],
        )


class Arbiter:
    """See the module docstring. Not thread-safe: the service calls it under its lock."""

    def __init__(self, robot: str, deadline: float, require=()):
        self.robot = robot
        self.deadline = deadline  # s wall per tick
        self.require = tuple(require)
        self.gate = TickGate()
        self.epoch = 0  # of the current run
        self.open: dict[int, list] = {}  # tick -> [sim t, wall deadline, overtaken]
        self.desires: dict[int, dict[str, Desire]] = {}  # tick -> name -> desire (this epoch)
        self.early: dict[str, Desire] = {}  # name -> newest desire of another (new?) epoch
        self.done: dict[int, None] = {}  # the last DONE resolved ticks, oldest first
        self.last_open = -1  # the tick opened last
        self.seen: dict[str, list] = {}  # name -> [priority, state, wall time last heard]
        self.live: set[str] = set()  # as of the last ``due``
        self.late: dict[str, int] = {}  # name -> ticks it missed while live
        self.refusal: str | None = None  # why the last desire was refused (None: not refused)
        self.runs = 0  # epochs started
        self.stale = 0  # desires for ticks already resolved or out of reach
        self._missing: tuple[str, ...] = ()  # as of the last resolved tick (for logging)

    # input ---------------------------------------------------------------------------------
    def on_sonar(self, tick: int, t: float, now: float, epoch: int = 0) -> str:
        """Open ``tick``; the gate's verdict (``NEW``/``OK`` admitted, others dropped)."""
        verdict = self.gate.admit(epoch, tick)
        if verdict == NEW:
            self._new_run(epoch)
        elif verdict != OK:
            return verdict
        if tick in self.done or tick in self.open:
            return verdict  # a duplicate
        for k, entry in self.open.items():  # older open ticks: their moment has passed
            if k < tick:
                entry[2] = True
        self.open[tick] = [t, now + self.deadline, False]
        self.last_open = tick
        return verdict

    def on_desire(self, name: str, desire: Desire, now: float | None = None) -> bool:
        """Store a desire under ``name`` (the key's last chunk); True if it may make a tick due.

        False: ignored (stale, another epoch) or refused (``refusal`` then says why)."""
        now = time.monotonic() if now is None else now
        self.refusal = self._refuse(name, desire)
        if self.refusal is not None:
            return False
        entry = self.seen.get(name)
        if entry is None:
            self.seen[name] = [desire.priority, desire.state, now]
        else:
            entry[0], entry[1], entry[2] = desire.priority, desire.state, now
        if self.gate.epoch is None or desire.epoch != self.epoch:
            if self.gate.epoch is None or desire.tick <= FRESH:
                self.early[name] = desire  # perhaps the next run, its sonar still on the way
            return False
        if not self._in_reach(desire.tick):
            self.stale += 1
            return False
        self.desires.setdefault(desire.tick, {})[name] = desire
        return desire.tick in self.open

    def _refuse(self, name: str, desire: Desire) -> str | None:
        if desire.robot != self.robot:
            return f"desire for robot {desire.robot!r}, not {self.robot!r}"
        if not is_chunk(name):
            return "behaviour name: use letters, digits, '_', '.' or '-', at most 64 characters"
        if name not in self.seen and len(self.seen.keys() | self.live) >= MAX_BEHAVIOURS:
            gone = [n for n in self.seen if n not in self.live]
            if name not in self.live or not gone:
                return f"more than {MAX_BEHAVIOURS} behaviour names for {self.robot}"
            del self.seen[min(gone, key=lambda n: self.seen[n][2])]  # a live one comes first
        return None

    def _in_reach(self, tick: int) -> bool:
        """Near the tick opened last (arrival order: a forged far-future one is overtaken by
        the next real sonar, not a high-water mark), and not resolved yet."""
        last = self.last_open
        return tick not in self.done and last - AHEAD <= tick <= last + LEAD

    def _new_run(self, epoch: int) -> None:
        """A new epoch: forget the old run's ticks; keep early desires of this one."""
        if self.runs:
            log.info("arbiter %s: new run (epoch %d), old ticks dropped", self.robot, epoch)
        self.runs += 1
        self.epoch = epoch
        self.open.clear()
        self.desires.clear()
        self.done.clear()
        self.last_open = self.gate.tick  # the tick that starts the run, opened next
        early, self.early = self.early, {}
        for name, d in early.items():
            if d.epoch == epoch and self._in_reach(d.tick):
                self.desires.setdefault(d.tick, {})[name] = d

    # output --------------------------------------------------------------------------------
    def due(self, now: float, live: set[str]) -> list[Verdict]:
        """Resolve every open tick that is complete, overtaken or past its deadline, oldest
        first. ``live``: the behaviour names whose tokens are up (bounded here)."""
        self.live = self._bound(live)
        out = []
        for tick in sorted(self.open):
            t, deadline, overtaken = self.open[tick]
            got = self.desires.get(tick, {})
            if overtaken or now >= deadline or self.live <= got.keys():
                out.append(self._resolve(tick, t))
        self._forget(now)
        return out

    def _bound(self, live) -> set[str]:
        """Valid names only, at most MAX_BEHAVIOURS: required first, then known, then by name."""
        names = {n for n in live if is_chunk(n)}
        if len(names) <= MAX_BEHAVIOURS:
            return names
        rank = sorted(names, key=lambda n: (n not in self.require, n not in self.seen, n))
        return set(rank[:MAX_BEHAVIOURS])

    def _resolve(self, tick: int, t: float) -> Verdict:
        live = self.live
        got = {n: d for n, d in self.desires.get(tick, {}).items() if n in live}
        res = resolve(got.values())
        missing = [n for n in self.require if n not in got]
        if missing:
            cmd = _stop(self.robot, tick, t, self.epoch)
        else:
            try:
                cmd = res.command(self.robot, tick, t, source="arbiter", epoch=self.epoch)
            except DecodeError as exc:  # desires are checked, but a tick must never stay open
                log.error("tick %d: the resolution is no valid command (%s): stop", tick, exc)
                cmd = _stop(self.robot, tick, t, self.epoch)
        self._note(tick, live, got, missing)
        seen = {n: (e[0], e[1]) for n, e in self.seen.items()}
        verdict = Verdict(cmd, res, got, frozenset(live), seen, missing, self.require)
        del self.open[tick]
        self.done[tick] = None
        while len(self.done) > DONE:
            del self.done[next(iter(self.done))]
        for k in [k for k in self.desires if k <= tick and k not in self.open]:
            del self.desires[k]
        return verdict

    def _note(self, tick: int, live, got, missing) -> None:
        """Count and log the live behaviours that missed the deadline, and required ones
        going missing or coming back."""
        for name in live:
            if name not in got:
                n = self.late[name] = self.late.get(name, 0) + 1
                if n <= 10 or n % 100 == 0:
                    log.warning("%s missed tick %d (live, no desire; #%d)", name, tick, n)
        now_missing = tuple(missing)
        if now_missing != self._missing:
            if now_missing:
                log.warning("required %s missing at tick %d: commanding stop", now_missing, tick)
            else:
                log.info("required behaviours back at tick %d", tick)
            self._missing = now_missing

    def _forget(self, now: float) -> None:
        """Drop names neither live nor heard for FORGET_S (and their counters)."""
        old = [n for n, e in self.seen.items() if n not in self.live and now - e[2] > FORGET_S]
        for name in old:
            del self.seen[name]
        for name in [n for n in self.late if n not in self.seen and n not in self.live]:
            del self.late[name]


def _stop(robot: str, tick: int, t: float, epoch: int) -> Command:
    """The stop command for a tick: v = 0, rot_vel = 0."""
    return Command(robot=robot, tick=tick, t=t, v=0.0, rot_vel=0.0, source="arbiter", epoch=epoch)
