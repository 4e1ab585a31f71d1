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

from brooks.logs import clip
from brooks.messages import Clock

CELL = 40
"""Characters of a name shown in the panel (a longer one ends in "...(N chars)")."""
SHOWN = 8
"""Names listed in one health line before "and N more"."""
STALE_TICKS = 20
"""Ticks (2 s at 10 Hz) the arbiter's status may trail the clock before the panel says so."""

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


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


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


def behaviour_text(r, clock: Clock | None = None) -> str:
    """Winner line, missing required behaviours, a stale-status warning, and a table of
    behaviours for one robot's state (highest priority first)."""
    if r is None:
        return "no robot yet"
    st = r.status
    if st is None:
        return f"**{cell(r.robot)}**: waiting for the arbiter"
    cmd = st.cmd
    turn = (
        f"heading {math.degrees(cmd.heading):+.0f}°"
        if cmd.heading is not None
        else f"rot {cmd.rot_vel:+.2f} rad/s"
        if cmd.rot_vel is not None
        else "no turn"
    )
    rows = [f"**winner: {cell(st.winner) or 'none'}** · tick {st.tick}  "]
    if st.missing:
        rows.append(f"**STOP: required behaviour missing: {names_text(list(st.missing))}**  ")
    if clock is not None and clock.epoch == st.epoch and clock.tick - st.tick > STALE_TICKS:
        rows.append(f"**arbiter silent**: its last status is {clock.tick - st.tick} ticks old  ")
    rows += [
        f"map {r.n_points // 2} points, {len(r.lines) // 4} lines  ",
        f"cmd v {cmd.v:+.3f} m/s, {turn}",
        "",
        "| behaviour | prio | state | alive | answered | suppressed | required |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, b in sorted(r.behaviours.items(), key=lambda kv: (-kv[1]["priority"], kv[0])):
        label = f"**{cell(name)}**" if name == st.winner else cell(name)
        rows.append(
            f"| {label} | {b['priority']} | {cell(b['state'])} | "
            f"{'alive' if b['alive'] else 'dead'} | {_yes(b['answered'])} | "
            f"{_yes(b['suppressed'])} | {_yes(b.get('required', False))} |"
        )
    return "\n".join(rows)
