"""Unit tests of the ARIA priority-resolver arithmetic."""

from __future__ import annotations

import pytest
from brooks.services.arbiter.resolver import resolve

from brooks.messages import Channel, Desire


def d(name, prio, **chans):
    chans = {k: Channel(*v) if isinstance(v, tuple) else Channel(v) for k, v in chans.items()}
    return Desire(robot="r0", name=name, tick=1, t=0.1, priority=prio, state="S", **chans)


def test_nothing_means_stop():
    r = resolve([d("a", 50)])  # an explicit no-opinion desire
    assert r.v == 0.0 and r.rot_vel == 0.0 and r.heading is None
    assert r.winner == "" and r.active == set()


def test_aria_documented_average():
    # -100 mm/s at 1.0 and 200 mm/s at 0.5, equal priority: (-100 + 100) / 1.5 = 0 at 1.0
    r = resolve([d("a", 50, vel=(-0.1, 1.0)), d("b", 50, vel=(0.2, 0.5))])
    assert r.v == pytest.approx(0.0, abs=1e-12)
    assert r.strengths["vel"] == 1.0
    assert r.contributed == {"a", "b"} and r.winner == "a"


def test_subsumption_strength_one_locks():
    r = resolve([d("wander", 50, vel=0.05, heading=0.0), d("avoid", 70, vel=0.025, heading=2.0)])
    assert r.v == 0.025 and r.heading == 2.0
    assert r.winner == "avoid" and r.suppressed == {"wander"}


def test_lower_priority_gets_the_leftover():
    # high 0.4 at 0.5; low 1.0 at 1.0 -> other = 0.5; (0.5*0.4 + 0.5*1.0) / 1.0 = 0.7
    r = resolve([d("hi", 60, vel=(0.4, 0.5)), d("lo", 50, vel=(1.0, 1.0))])
    assert r.v == pytest.approx(0.7) and r.strengths["vel"] == pytest.approx(1.0)
    assert r.contributed == {"hi", "lo"} and r.winner == "hi"


def test_tiny_strength_counts_as_zero():
    r = resolve([d("a", 60, vel=(0.5, 1e-7)), d("b", 50, vel=0.1)])
    assert r.v == pytest.approx(0.1) and r.winner == "b" and r.suppressed == {"a"}


def test_limits_most_restrictive_whatever_priority():
    r = resolve([d("fast", 70, vel=0.5, max_vel=0.8), d("slow", 10, max_vel=0.2)])
    assert r.v == pytest.approx(0.2)
    r = resolve([d("back", 70, vel=-0.5), d("lim", 10, max_neg_vel=-0.1)])
    assert r.v == pytest.approx(-0.1)
    r = resolve([d("spin", 70, rot_vel=1.5), d("lim", 10, max_rot_vel=0.5)])
    assert r.rot_vel == pytest.approx(0.5) and "lim" in r.contributed


def test_heading_excludes_lower_rot_vel():
    r = resolve([d("h", 60, heading=(0.3, 0.5)), d("r", 50, rot_vel=(1.0, 1.0))])
    assert r.heading == pytest.approx(0.3) and r.rot_vel is None
    assert r.suppressed == {"r"}


def test_rot_vel_excludes_lower_heading():
    r = resolve([d("r", 60, rot_vel=(0.2, 0.3)), d("h", 50, heading=(1.0, 1.0), vel=0.1)])
    assert r.rot_vel == pytest.approx(0.2) and r.heading is None
    assert r.v == pytest.approx(0.1)  # h still contributes its velocity
    assert r.contributed == {"r", "h"} and r.winner == "r"


def test_turn_without_velocity_stops_translation():
    r = resolve([d("a", 50, heading=1.0)])
    assert r.v == 0.0 and r.heading == 1.0


def test_command_from_resolution():
    cmd = resolve([d("a", 50, vel=0.1, heading=0.2)]).command("r0", 7, 0.7)
    assert (cmd.tick, cmd.v, cmd.heading, cmd.rot_vel, cmd.source) == (7, 0.1, 0.2, None, "arbiter")
