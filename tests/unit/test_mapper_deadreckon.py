"""Dead reckoning against closed-form straight runs, spins and arcs."""

import math

import pytest
from brooks.services.mapper.deadreckon import DeadReckoner

R, L, TR = 0.0975, 1.0 / 3.0, 78_400
PER_M = TR / (2 * math.pi * R)  # ticks per metre of wheel travel


def drive(dr, left_m, right_m, steps):
    """Feed ``steps`` equal increments reaching the given wheel travels (m)."""
    for k in range(1, steps + 1):
        dr.update(round(left_m * PER_M * k / steps), round(right_m * PER_M * k / steps))
    return dr.pose


def test_straight_run_follows_the_start_heading():
    dr = DeadReckoner(R, L, TR, 1.0, 2.0, math.radians(30))
    x, y, th = drive(dr, 2.0, 2.0, 20)
    assert x == pytest.approx(1.0 + 2.0 * math.cos(math.radians(30)), abs=1e-4)
    assert y == pytest.approx(2.0 + 2.0 * math.sin(math.radians(30)), abs=1e-4)
    assert th == pytest.approx(math.radians(30), abs=1e-6)


def test_spin_in_place_turns_ccw_for_right_wheel_forward():
    dr = DeadReckoner(R, L, TR)
    arc = math.pi / 2 * L / 2  # each wheel's travel for a quarter turn
    x, y, th = drive(dr, -arc, arc, 10)
    assert th == pytest.approx(math.pi / 2, abs=1e-4)
    assert math.hypot(x, y) < 1e-4


@pytest.mark.parametrize("midpoint, tol", [(False, 0.02), (True, 1e-4)])
def test_quarter_arc_matches_the_circle(midpoint, tol):
    # radius 1 m to the left: wheels travel (rho -/+ L/2) * angle
    rho, ang = 1.0, math.pi / 2
    dr = DeadReckoner(R, L, TR, midpoint=midpoint)
    x, y, th = drive(dr, (rho - L / 2) * ang, (rho + L / 2) * ang, 50)
    assert th == pytest.approx(ang, abs=1e-4)
    # closed form: (rho sin a, rho (1 - cos a)) = (1, 1)
    assert x == pytest.approx(1.0, abs=tol)
    assert y == pytest.approx(1.0, abs=tol)


def test_report_formula_uses_the_heading_before_the_step():
    # one step that turns a quarter and travels 1000 ticks' worth: the report's formula moves
    # along the old heading (+x); the midpoint variant along the mean heading (+45 deg)
    turn = round(math.pi / 2 * L / 2 * PER_M)
    d = 1000 / PER_M
    report = DeadReckoner(R, L, TR)
    x, y, _ = report.update(-turn + 1000, turn + 1000)
    assert (x, y) == (pytest.approx(d, rel=1e-9), pytest.approx(0.0, abs=1e-12))
    mid = DeadReckoner(R, L, TR, midpoint=True)
    x, y, _ = mid.update(-turn + 1000, turn + 1000)
    assert x == pytest.approx(d / math.sqrt(2), rel=1e-4)
    assert y == pytest.approx(d / math.sqrt(2), rel=1e-4)


def test_from_info_and_reset():
    class Info:
        wheel_radius, wheelbase, ticks_per_rev = R, L, TR
        start_x, start_y, start_theta = 6.0, 3.35, 0.0

    dr = DeadReckoner.from_info(Info())
    assert dr.pose == (6.0, 3.35, 0.0)
    dr.reset(0.0, 0.0, 0.0, 500, 500)
    assert dr.update(500, 500) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        DeadReckoner(0.0, L, TR)
