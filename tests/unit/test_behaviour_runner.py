"""Unit tests of the runner's pairing of odom and sonar, and of building behaviours."""

from __future__ import annotations

import pytest
from brooks.services.behaviours.runner import Pairer, RunnerOptions, behaviour_of

from brooks.behaviour import parse_value
from brooks.messages import Sonar
from tests.conftest import odom_at as odom


def sonar(tick):
    return Sonar(robot="r0", tick=tick, t=tick * 0.1, ranges=[5.0] * 16, max_range=5.0)


def test_pairs_same_tick_in_either_order():
    p = Pairer()
    assert p.add(odom(1)) is None
    o, s = p.add(sonar(1))
    assert o.tick == s.tick == 1
    assert p.add(sonar(2)) is None
    o, s = p.add(odom(2))
    assert (o.tick, s.tick) == (2, 2)


def test_never_pairs_different_ticks_and_drops_stale():
    p = Pairer()
    assert p.add(odom(1)) is None
    assert p.add(sonar(2)) is None  # tick 1's sonar was lost
    assert p.add(odom(2)) is not None
    assert p.add(sonar(1)) is None  # late: older than the last paired tick
    assert p.add(odom(2)) is None  # duplicate
    assert p.odom == {} and p.sonar == {}


def test_memory_stays_bounded_when_one_stream_stops():
    p = Pairer()
    for k in range(100):
        p.add(odom(k))
    assert len(p.odom) <= 8


def test_options_pass_the_seed_only_when_taken():
    w = behaviour_of(
        RunnerOptions(impl="wander", name="w2", priority=55, seed=9, params={"speed": 0.1})
    )
    assert (w.name, w.priority, w.seed, w.speed) == ("w2", 55, 9, 0.1)
    a = behaviour_of(RunnerOptions(impl="avoid", seed=9))  # Avoid has no seed: not passed
    assert a.name == "avoid" and a.priority == 70
    with pytest.raises(ValueError, match="avoid: bad parameters"):
        behaviour_of(RunnerOptions(impl="avoid", params={"bogus": 1}))


def test_parse_value():
    assert parse_value("0.3") == 0.3 and parse_value("true") is True
    assert parse_value("True") is True and parse_value("left") == "left"
