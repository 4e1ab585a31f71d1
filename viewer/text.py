"""The panel's text: clock and runs, the robot's winner and behaviour table, the stack's health.

Pure functions of a ``Snapshot`` (or one ``RobotState``), so they are tested without a browser.
Every piece of text that came from the wire goes through ``cell``: clipped (``brooks.logs.clip``)
and with markdown's special characters escaped, so a hostile name can neither flood the panel nor
break its table.
"""

from __future__ import annotations

import math
import re
import time

from brooks.viewer.robot import REMOVED_S

from brooks.logs import clip
from brooks.messages import Clock

CELL = 40
"""Characters of a name shown in the panel (a longer one ends in "...(N chars)")."""
SHOWN = 8
"""Names listed in one health line before "and N more"."""
STALE_TICKS = 20
"""Ticks (2 s at 10 Hz) the arbiter's status may trail the clock before the panel says so."""
STALE_S = 1.0
"""s (wall) a winner, command or speed may be old before the panel says "stale N s"."""
NAME_CELL = 14
"""Characters of a behaviour name in the table (a longer one is cut with "…", shown in full
under the table)."""
STATE_CELL = 14
"""Characters of a state in the table (cut with "…"; the full state is under the table)."""
FULL = 64
"""Characters of a name or state in the full-text line (the wire's ``MAX_NAME``)."""
GREY = "#999"
"""The colour of a removed row."""

_SPECIAL = re.compile(r"([\\`*_{}\[\]#|<>~])")
"""Characters that could start emphasis, code, a link, HTML, a heading or a table cell."""


def cell(text: object, limit: int = CELL) -> str:
    """``text`` clipped to ``limit`` characters, on one line, markdown characters escaped."""
    one_line = " ".join(str(text).split())
    return _SPECIAL.sub(r"\\\1", clip(one_line, limit))


def names_text(names: list[str]) -> str:
    """At most SHOWN names, each through ``cell``, then "and N more"."""
    shown = ", ".join(cell(n) for n in names[:SHOWN])
    return f"{shown} and {len(names) - SHOWN} more" if len(names) > SHOWN else shown


def reset_text(snap) -> str:
    """The last new run the clock showed, e.g. "reset at 20:14:03: new run (epoch 77), tick 0
    · 1 reset seen"; empty before any reset."""
    last = snap.last_reset
    if last is None:
        return ""
    at = time.strftime("%H:%M:%S", time.localtime(last.wall))
    seen = f"{snap.resets} reset{'s' if snap.resets != 1 else ''} seen"
    return f"reset at {at}: new run (epoch {last.epoch}), tick {last.tick} · {seen}"


def clock_text(snap) -> str:
    """The Simulation section's markdown: time, tick, mode, the last reset, ignored messages."""
    c = snap.clock
    if c is None:
        return "**sim**: waiting for the simulator"
    state = "paused" if c.paused else "running"
    speed = "lock-step" if c.mode == "lockstep" else f"x{c.speed:g}"
    world = cell(snap.world.name) if snap.world is not None else "?"
    rows = [
        f"**t** {c.t:.1f} s · **tick** {c.tick}  ",
        f"**mode** {cell(c.mode)} ({speed}) · {state} · {world}  ",
        f"**run** epoch {c.epoch}",
    ]
    reset = reset_text(snap)
    if reset:
        rows[-1] += "  "
        rows.append(reset)
    ignored = {k: n for k, n in (snap.ignored or {}).items() if n}
    if ignored:
        rows[-1] += "  "
        rows.append("ignored: " + ", ".join(f"{n} {k}" for k, n in ignored.items()))
    return "\n".join(rows)


def health_text(snap) -> str:
    """The supervisor's view: which services are not running (state, e.g. ``stalled``,
    ``silent``, ``backoff``) and which restarted."""
    services = snap.services
    if services is None:
        return "**services**: no supervisor answered"
    if not services:
        return "**services**: none"
    down = [s for s in services if s.state != "running"]
    restarted = [s for s in services if s.restarts > 0]
    running = len(services) - len(down)
    if down:
        listed = names_text([f"{s.name} ({s.state})" for s in down])
        rows = [f"**services not running**: {listed} · {running} running"]
    else:
        rows = [f"**services**: all {running} running"]
    if restarted:
        rows[-1] += "  "
        rows.append("restarted: " + names_text([f"{s.name} x{s.restarts}" for s in restarted]))
    return "\n".join(rows)


def age_text(at: float, now: float | None, clock: Clock | None = None) -> str:
    """ " · **stale 3.2 s**" when a value that arrived at ``at`` (monotonic s) is older than
    ``STALE_S`` at ``now`` (" (sim paused)" added while the clock says so); else empty."""
    if now is None or now - at <= STALE_S:
        return ""
    age = now - at
    shown = f"{age:.1f} s" if age < 100 else f"{age:.0f} s" if age < 1e6 else "long"
    paused = " (sim paused)" if clock is not None and clock.paused else ""
    return f" · **stale {shown}**{paused}"


def short(text: object, limit: int) -> str:
    """``text`` on one line, cut to ``limit`` characters with an ellipsis, escaped."""
    one_line = " ".join(str(text).split())
    if len(one_line) > limit:
        one_line = one_line[: limit - 1] + "…"
    return _SPECIAL.sub(r"\\\1", one_line)


def command_text(cmd) -> str:
    """The arbiter's command with its units: forward speed, and the heading change (relative to
    the robot's current heading, ``Command.heading``) or the turn rate."""
    if cmd.heading is not None:
        turn = f"heading change {cmd.heading:+.3f} rad ({math.degrees(cmd.heading):+.0f}°)"
    elif cmd.rot_vel is not None:
        turn = f"turn rate {cmd.rot_vel:+.2f} rad/s"
    else:
        turn = "no turn"
    return f"**command**: forward {cmd.v:+.3f} m/s, {turn}"


def _status(b: dict) -> str:
    """The row's status cell: ``alive``, ``dead``, ``dead (stopped)`` (the supervisor's state
    when not running) or ``removed``, then what is unusual: ``no answer`` (alive, but its
    desire missed the tick), ``suppressed``, ``required``."""
    if b.get("removed") is not None:
        words = ["removed"]
    elif b["alive"]:
        words = ["alive"] + ([] if b["answered"] else ["no answer"])
    else:
        svc = b.get("service")
        words = [f"dead ({cell(svc)})" if svc and svc != "running" else "dead"]
    words += ["suppressed"] * bool(b["suppressed"]) + ["required"] * bool(b.get("required"))
    return ", ".join(words)


def _shown_rows(r, now: float | None) -> list[tuple[str, dict]]:
    """Rows highest priority first; a removed one only for ``REMOVED_S`` after its removal."""
    rows = sorted(r.behaviours.items(), key=lambda kv: (-kv[1]["priority"], kv[0]))
    return [
        (n, b)
        for n, b in rows
        if now is None or b.get("removed") is None or now - b["removed"] <= REMOVED_S
    ]


def behaviour_text(r, clock: Clock | None = None, now: float | None = None) -> str:
    """Winner line, missing required behaviours, a stale-status warning, the command and the
    robot's speed with units, and a table of behaviours for one robot's state (highest priority
    first; names and states cut to fit, the full ones under it). ``now`` (the state's monotonic
    s) marks values older than ``STALE_S`` and hides rows removed ``REMOVED_S`` ago."""
    if r is None:
        return "no robot yet"
    st = r.status
    if st is None:
        return f"**{cell(r.robot)}**: waiting for the arbiter"
    stale = age_text(r.status_at, now, clock)
    rows = [f"**winner: {cell(st.winner) or 'none'}** · tick {st.tick}{stale}  "]
    if st.missing:
        rows.append(f"**STOP: required behaviour missing: {names_text(list(st.missing))}**  ")
    if clock is not None and clock.epoch == st.epoch and clock.tick - st.tick > STALE_TICKS:
        rows.append(f"**arbiter silent**: its last status is {clock.tick - st.tick} ticks old  ")
    rows.append(f"{command_text(st.cmd)}{stale}  ")
    if r.truth is not None:
        t = r.truth
        rows.append(
            f"**robot** (true): speed {t.v:+.3f} m/s, turn rate {t.w:+.2f} rad/s"
            f"{age_text(r.truth_at, now, clock)}  "
        )
    rows += [
        f"map {r.n_points // 2} points, {len(r.lines) // 4} lines",
        "",
        "| behaviour | prio | state | status |",
        "|---|---|---|---|",
    ]
    cut = []
    for name, b in _shown_rows(r, now):
        label = short(name, NAME_CELL)
        label = f"**{label}**" if name == st.winner else label
        state = short(b["state"], STATE_CELL)
        if len(name) > NAME_CELL or len(b["state"]) > STATE_CELL:
            cut.append(f"{cell(name, FULL)}: {cell(b['state'], FULL)}")
        cells = [label, str(b["priority"]), state, _status(b)]
        if b.get("removed") is not None:  # greyed until it leaves
            cells = [f'<span style="color:{GREY}">{c}</span>' for c in cells]
        rows.append(f"| {' | '.join(cells)} |")
    if cut:
        wrap = '<span style="overflow-wrap:anywhere">'  # a long word wraps in the panel
        rows += ["", "**in full** (name: state):  "] + [f"{wrap}{c}</span>  " for c in cut]
    return "\n".join(rows)
