"""The in-process loop (Simulator + behaviours + resolver, no Zenoh).

The report's goal on every map: 6,000 ticks, >= 0.10 m clearance, no collision, all win (seed
1); pre-emption is told as the distributed runner tells it; seeds and parameters are those of
every launcher.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import corpus_map

from brooks.behaviour import Behaviour, Observation, Wish, behaviour_seed
from brooks.launch.inprocess import make_behaviours, run
from brooks.launch.table import StackOptions, build_table

WORLDS = ["arena", "triangle.map", "ActivMediaLab.map", "office.map"]  # built-in, then corpus


@pytest.mark.timeout(120)
@pytest.mark.parametrize("world", WORLDS, ids=lambda w: Path(w).stem)
def test_keeps_clear_and_every_behaviour_wins(world):
    s = run(world if world == "arena" else str(corpus_map(world)), ticks=6000, seed=1)
    assert s.ticks == 6000
    assert s.collisions == 0
    assert s.min_clearance >= 0.10, f"min clearance {s.min_clearance:.3f} m at {s.worst_tick}"
    assert {"avoid", "follow", "wander"} <= {k for k, v in s.wins.items() if v > 0}
    assert s.distance > 20.0  # it explores rather than cowering


class Scripted(Behaviour):
    """Wishes to drive at 0.1 m/s on the ticks ``on(tick)`` says; records what it was told."""

    def __init__(self, name: str, priority: int, on, **base):
        super().__init__(name=name, priority=priority, **base)
        self.on, self.log = on, []

    def update(self, obs: Observation) -> Wish | None:
        self.log.append(("update", obs.tick))
        return Wish(vel=0.1) if self.on(obs.tick) else None

    def preempted(self, by: str) -> None:
        self.log.append(("preempted", by))


def told(b: Scripted) -> list[tuple[int, str]]:
    """(the tick of the last update before it, by) of every preempted call."""
    out, tick = [], -1
    for what, arg in b.log:
        if what == "update":
            tick = arg
        else:
            out.append((tick, arg))
    return out


def test_a_behaviour_that_loses_the_control_is_told_once_per_spell():
    high_on = lambda k: 10 <= k < 20 or 25 <= k < 28  # noqa: E731
    low = Scripted("low", 10, lambda k: True)
    mid = Scripted("mid", 50, high_on)  # always beaten by high while it has an opinion
    high = Scripted("high", 90, high_on)
    s = run("arena", ticks=30, seed=1, behaviours=[low, mid, high])
    assert told(low) == [(10, "high"), (25, "high")]  # before the next update, once a spell
    assert told(mid) == [] and told(high) == []  # never held it / yielded: not pre-emption
    assert s.preemptions == {"low": 2}
    assert s.wins == {"low": 17, "high": 13}


def test_in_process_seeds_and_parameters_are_the_launchers():
    table = build_table(StackOptions(seed=7, viewer=False, mapper=False))
    seeds = [int(s.args[s.args.index("--seed") + 1]) for s in table if s.kind == "behaviour"]
    assert seeds == [behaviour_seed(7, 0, j) for j in range(3)]
    wander = make_behaviours(seed=7)[2]
    assert wander.name == "wander" and wander.seed == seeds[2]
    with pytest.raises(ValueError, match="follow: bad parameters"):
        make_behaviours(("follow",), params={"follow": {"no_such_knob": 1}})
    follow = make_behaviours(("follow",), params={"follow": {"setpoint": 0.6}})[0]
    assert follow.setpoint == 0.6
