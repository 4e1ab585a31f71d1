"""The seed-claim metrics (brooks.launch.seedmetrics) on hand-made records, and the scenario
checks' ranges (``"OP VALUE and OP VALUE"``)."""

from __future__ import annotations

import math
from types import SimpleNamespace as NS

import pytest

from brooks.launch.scenario import ScenarioError, evaluate, load_scenario
from brooks.launch.seedmetrics import avoid_turns, centre_metrics, follow_side, follow_weave


def truth(tick, x=0.0, y=0.0, theta=0.0, clearance=1.0):
    return NS(tick=tick, robot="r0", x=x, y=y, theta=theta, clearance=clearance)


def status(tick, winner, **states):
    rows = [NS(name=n, state=s) for n, s in states.items()]
    return NS(tick=tick, robot="r0", winner=winner, behaviours=rows)


def test_avoid_turns_per_spell_and_where_they_began():
    # spell 1: ticks 2-4 turn +90 deg; spell 2: ticks 8-9 turn -30 deg
    theta = [0, 0, 0, 30, 60, 90, 90, 90, 90, 75, 60, 60]
    tr = [truth(k, x=2.0 + k, theta=math.radians(a)) for k, a in enumerate(theta)]
    st = [status(k, "avoid" if k in (2, 3, 4, 8, 9) else "cruise") for k in range(12)]
    m = avoid_turns(tr, st, centre=(0.0, 0.0, 1.0))
    assert m["avoid_first_turn_deg"] == pytest.approx(90.0)
    assert m["avoid_second_turn_deg"] == pytest.approx(-30.0)
    assert m["avoid_max_turn_deg"] == pytest.approx(90.0)
    assert m["avoid_centre_dist_min_m"] == pytest.approx(4.0)  # spell 1 began at x = 4
    none = avoid_turns(tr, [status(k, "cruise") for k in range(12)])
    assert none["avoid_first_turn_deg"] is None and none["avoid_second_turn_deg"] is None


def test_centre_orbit_counts_only_inside_the_shape():
    lap = [(math.cos(a), math.sin(a)) for a in [i * math.tau / 40 for i in range(41)]]
    far = [(10.0 * math.cos(a), 10.0 * math.sin(a)) for a in [i * math.tau / 40 for i in range(41)]]
    tr = [truth(k, x, y) for k, (x, y) in enumerate(lap)]
    assert centre_metrics(tr, (0.0, 0.0, 2.0))["centre_orbit_deg"] == pytest.approx(360.0)
    # a lap of the enclosure, far outside r, adds nothing (the old sweep counted it)
    tr_far = [truth(k, x, y) for k, (x, y) in enumerate(lap + far)]
    m = centre_metrics(tr_far, (0.0, 0.0, 2.0))
    assert m["centre_orbit_deg"] == pytest.approx(360.0)
    assert m["centre_inside_share"] == pytest.approx(41 / 82)
    assert m["centre_dist_max_m"] == pytest.approx(10.0)


def test_follow_weave_measures_a_sine_and_follow_side_its_sign():
    amp, wavelength, n = 0.05, 1.0, 600  # 0.015 m per tick: 6 m of path
    tr = [
        truth(k, x=0.015 * k, clearance=0.56 + amp * math.sin(math.tau * 0.015 * k / wavelength))
        for k in range(n)
    ]
    st = [status(k, "follow", follow="FOLLOW") for k in range(n)]
    m = follow_weave(tr, st, 0.5)
    assert m["follow_weave_amp_m"] == pytest.approx(amp, rel=0.05)
    assert m["follow_weave_wavelength_m"] == pytest.approx(wavelength, rel=0.05)
    side = follow_side(tr, st, 0.5)
    assert side["follow_far_share"] == 1.0  # 0.51-0.61 m: never nearer than 0.5
    assert side["follow_error_signed_mean_m"] == pytest.approx(0.06, abs=1e-3)
    # ticks follow did not win, or won IDLE, are not scored
    idle = [status(k, "follow", follow="IDLE") for k in range(n)]
    assert follow_weave(tr, idle, 0.5)["follow_weave_amp_m"] is None
    assert follow_side(tr, idle, 0.5)["follow_far_share"] is None


def test_a_range_check_needs_every_part():
    rows = evaluate({"a": 43.0, "b": -292.0}, {"a": "> 20 and < 90", "b": "> 20 and < 90"})
    assert [r["ok"] for r in rows] == [True, False]  # a negative orbit no longer passes "< 180"


def test_a_bad_range_part_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[expect]\norbit = ">= 1 and about 2"\n')
    with pytest.raises(ScenarioError, match="bad.toml: expect.orbit"):
        load_scenario(bad)


def test_avoid_turns_skip_a_tick_whose_true_pose_was_lost():
    # avoid wins ticks 2-4, but the Truth of tick 2 never arrived: the spell starts at tick 3
    theta = {0: 0, 1: 0, 3: 30, 4: 60, 5: 90, 6: 90}
    tr = [truth(k, x=2.0 + k, theta=math.radians(a)) for k, a in theta.items()]
    st = [status(k, "avoid" if k in (2, 3, 4) else "cruise") for k in range(7)]
    m = avoid_turns(tr, st, centre=(0.0, 0.0, 1.0))
    assert m["avoid_first_turn_deg"] == pytest.approx(60.0)
    assert m["avoid_centre_dist_min_m"] == pytest.approx(5.0)  # tick 3's pose, x = 5
