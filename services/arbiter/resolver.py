"""ARIA's ArPriorityResolver arithmetic as a pure function (aria-facts.md section 3).

Desires are taken from the highest priority down. Per channel (vel, heading, rot_vel):

- equal priorities average, weighted by strength: value = sum(v*s)/sum(s),
  strength = min(sum(s), 1);
- a lower priority only gets the strength left over: other = min(s_low, 1 - s_high),
  value = (s_high*v_high + other*v_low) / (s_high + other); strength 1 locks (subsumption);
- strengths below 1e-6 count as 0;
- heading and rot_vel exclude each other: once one has strength, lower priorities' other one is
  ignored (within one priority, the one with more strength wins, heading on a tie);
- limit channels (max_vel, max_neg_vel, max_rot_vel) take the most restrictive value whatever
  the priority; max_neg_vel is read as a magnitude; max_rot_vel bounds rot_vel only;
- nothing set means stop: v = 0 and rot_vel = 0.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field

from brooks.messages import Command

EPS = 1e-6
MOTION = ("vel", "heading", "rot_vel")
LIMITS = ("max_vel", "max_neg_vel", "max_rot_vel")


def _strength(ch) -> float:
    return ch.strength if ch is not None and ch.strength >= EPS else 0.0


@dataclass
class Resolution:
    """The merged result: the motion, who shaped it and who was left out."""

    v: float = 0.0  # m/s
    heading: float | None = None  # rad, change of heading
    rot_vel: float | None = None  # rad/s
    strengths: dict[str, float] = field(default_factory=dict)  # per motion channel
    winner: str = ""  # highest-priority behaviour that contributed, "" for none
    active: set[str] = field(default_factory=set)  # had an opinion
    contributed: set[str] = field(default_factory=set)
    suppressed: set[str] = field(default_factory=set)  # had an opinion, got no strength

    def command(
        self, robot: str, tick: int, t: float, source: str = "arbiter", epoch: int = 0
    ) -> Command:
        """The Command answering ``tick`` of run ``epoch``."""
        return Command(
            robot=robot,
            tick=tick,
            t=t,
            v=self.v,
            heading=self.heading,
            rot_vel=self.rot_vel,
            source=source,
            epoch=epoch,
        )


def resolve(desires) -> Resolution:
    """Combine desires (anything with ``name``, ``priority`` and the Desire channels)."""
    res = Resolution()
    acc = {c: [0.0, 0.0] for c in MOTION}  # value, strength
    limits: dict[str, float] = {}
    by_prio = defaultdict(list)
    for d in desires:
        chans = [getattr(d, c, None) for c in MOTION + LIMITS]
        if any(ch is not None for ch in chans):
            res.active.add(d.name)
            by_prio[d.priority].append(d)
    movers: dict[str, tuple[int, float]] = {}  # contributed to motion: priority, strength
    for prio in sorted(by_prio, reverse=True):
        group = sorted(by_prio[prio], key=lambda d: d.name)
        for d in group:
            for c in LIMITS:
                ch = getattr(d, c, None)
                if _strength(ch) > 0.0:
                    limits[c] = min(limits.get(c, math.inf), abs(ch.value))
                    res.contributed.add(d.name)
        allowed = _allowed_turn_channel(acc, group)
        for c in MOTION:
            if c in ("heading", "rot_vel") and c != allowed:
                continue
            s_sum = sum(_strength(getattr(d, c, None)) for d in group)
            if s_sum <= 0.0:
                continue
            v_avg = (
                sum(
                    getattr(d, c).value * _strength(getattr(d, c))
                    for d in group
                    if _strength(getattr(d, c, None)) > 0.0
                )
                / s_sum
            )
            s_grp = min(s_sum, 1.0)
            v_hi, s_hi = acc[c]
            other = min(s_grp, 1.0 - s_hi)
            if other < EPS:
                continue
            acc[c] = [(s_hi * v_hi + other * v_avg) / (s_hi + other), s_hi + other]
            for d in group:
                s = _strength(getattr(d, c, None))
                if s > 0.0:
                    res.contributed.add(d.name)
                    movers[d.name] = (prio, movers.get(d.name, (prio, 0.0))[1] + s)
    if movers:  # highest priority, then most strength, then name
        res.winner = min(movers, key=lambda n: (-movers[n][0], -movers[n][1], n))
    res.suppressed = res.active - res.contributed
    res.strengths = {c: acc[c][1] for c in MOTION}
    v = acc["vel"][0] if acc["vel"][1] > 0.0 else 0.0
    v = min(v, limits.get("max_vel", math.inf))
    v = max(v, -limits.get("max_neg_vel", math.inf))
    res.v = v
    if acc["heading"][1] > 0.0:
        res.heading = acc["heading"][0]
    else:
        rv = acc["rot_vel"][0] if acc["rot_vel"][1] > 0.0 else 0.0
        lim = limits.get("max_rot_vel", math.inf)
        res.rot_vel = max(-lim, min(lim, rv))
    return res


def _allowed_turn_channel(acc, group) -> str:
    """Which of heading / rot_vel this priority group may use."""
    if acc["heading"][1] > 0.0:
        return "heading"
    if acc["rot_vel"][1] > 0.0:
        return "rot_vel"
    s_h = sum(_strength(getattr(d, "heading", None)) for d in group)
    s_r = sum(_strength(getattr(d, "rot_vel", None)) for d in group)
    return "rot_vel" if s_r > s_h else "heading"
