"""Unit tests of the report's behaviours: the smallest observation in, the desire out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from brooks.services.behaviours.avoid import Avoid
from brooks.services.behaviours.follow import Follow
from brooks.services.behaviours.wander import Wander

from brooks.behaviour import Observation, Wish, load_behaviour, registered
from brooks.messages import RobotInfo
from brooks.robots import PEOPLEBOT

RING = np.array(PEOPLEBOT.sonar)
FAR = 5.0


def info() -> RobotInfo:
    return RobotInfo(
        robot="r0",
        model="peoplebot",
        radius=0.34,
        wheelbase=0.333,
        wheel_radius=0.0975,
        ticks_per_rev=78400,
        max_vel=0.75,
        max_rot_vel=1.74,
        sonar_x=list(RING[:, 0]),
        sonar_y=list(RING[:, 1]),
        sonar_heading=list(RING[:, 2]),
        max_range=FAR,
        start_x=0.0,
        start_y=0.0,
        start_theta=0.0,
    )


def obs(ranges=None, tick=0, x=0.0, y=0.0, theta=0.0) -> Observation:
    r = np.full(16, FAR) if ranges is None else np.asarray(ranges, dtype=float)
    return Observation(
        tick=tick,
        t=tick * 0.1,
        ranges=r,
        sonar_x=RING[:, 0].copy(),
        sonar_y=RING[:, 1].copy(),
        sonar_heading=RING[:, 2].copy(),
        max_range=FAR,
        x=x,
        y=y,
        theta=theta,
    )


def with_range(i: int, body_clearance: float) -> np.ndarray:
    """Ranges with transducer i seeing an echo ``body_clearance`` m from the body (approx.)."""
    r = np.full(16, FAR)
    # the echo point is at |(sx, sy) + r (cos h, sin h)| = 0.34 + c; solve for r
    sx, sy, h = RING[i]
    target = 0.34 + body_clearance
    b = sx * math.cos(h) + sy * math.sin(h)
    r[i] = -b + math.sqrt(b * b - (sx * sx + sy * sy - target * target))
    return r


def make(cls, **kw):
    b = cls(**kw)
    b.setup(info())
    b.initialise()
    return b


def test_registered_and_load():
    assert {"avoid", "follow", "wander"} <= set(registered())
    assert load_behaviour("avoid") is Avoid
    with pytest.raises(KeyError, match="registered"):
        load_behaviour("no-such-behaviour")


def test_clearance_is_from_the_body():
    o = obs(with_range(3, 0.2))
    assert o.clearances(0.34)[3] == pytest.approx(0.2)
    assert math.isinf(o.clearances(0.34)[0])  # no echo


def test_wish_to_desire():
    d = Wish(vel=0.1, heading=(0.5, 0.25)).to_desire("r0", "x", 3, 0.3, 60, "S")
    assert d.vel.value == 0.1 and d.vel.strength == 1.0
    assert d.heading.strength == 0.25 and d.rot_vel is None and d.has_opinion


def test_avoid_idle_when_clear():
    a = make(Avoid)
    assert a.update(obs()) is None and a.state == "IDLE"
    # 0.3 m from the body is outside the 0.25 m proximity
    assert a.update(obs(with_range(4, 0.3))) is None


def test_avoid_obstacle_on_the_right_turns_left():
    a = make(Avoid)
    w = a.update(obs(with_range(5, 0.2)))  # transducer 5 looks -30 deg (right)
    assert a.state == "TURN_LEFT"
    assert w.vel == (0.025, 1.0) and w.heading[0] == pytest.approx(math.radians(135))


def test_avoid_obstacle_on_the_left_turns_right_and_keeps_turning():
    a = make(Avoid)
    w = a.update(obs(with_range(2, 0.2)))  # +30 deg (left)
    assert a.state == "TURN_RIGHT" and w.heading[0] == pytest.approx(-math.radians(135))
    # next tick the obstacle is now seen on the right: keep turning right, no dithering
    w = a.update(obs(with_range(5, 0.15)))
    assert a.state == "TURN_RIGHT" and w.heading[0] < 0
    assert a.update(obs()) is None and a.state == "IDLE"


def test_avoid_head_on_turns_left():
    a = make(Avoid)
    r = np.minimum(with_range(3, 0.2), with_range(4, 0.2))
    a.update(obs(r))
    assert a.state == "TURN_LEFT"


def test_avoid_ignores_far_side_and_rear():
    a = make(Avoid)
    assert a.update(obs(with_range(0, 0.2))) is None  # 90 deg side, outside 0.12 m
    assert a.update(obs(with_range(11, 0.05))) is None  # behind


def test_avoid_close_side_obstacle_turns_away_on_the_spot():
    a = make(Avoid)
    w = a.update(obs(with_range(7, 0.08)))  # -90 deg side (right), inside 0.12 m
    assert a.state == "TURN_LEFT" and w.vel[0] == 0.0  # closer than stop_distance


def test_follow_idle_beyond_detect():
    f = make(Follow)
    assert f.update(obs(with_range(1, 1.2))) is None and f.state == "IDLE"


def test_follow_left_edge_too_far_turns_left():
    f = make(Follow)
    # edge 0.7 m from the body on the left (transducer 1, +50 deg): e = 200 mm
    # first tick: P = 0.03*200 = 6, I = 0.00005*200 = 0.01, D = 0 -> +6.01 deg
    w = f.update(obs(with_range(1, 0.7)))
    assert f.state == "FOLLOW" and f.side == 1
    assert w.heading[0] == pytest.approx(math.radians(6.01), rel=1e-3)
    assert w.vel[0] == pytest.approx(0.15)


def test_follow_right_edge_too_close_turns_left_away():
    f = make(Follow)
    # edge 0.3 m on the right (transducer 6, -50 deg): e = -200 mm -> out -6.01, side -1
    w = f.update(obs(with_range(6, 0.3)))
    assert f.side == -1 and w.heading[0] == pytest.approx(math.radians(6.01), rel=1e-3)


def test_follow_derivative_damps_closing_in():
    f = make(Follow)
    f.update(obs(with_range(1, 0.6)))  # e = 100
    w = f.update(obs(with_range(1, 0.55)))  # e = 50: P 1.5, I 0.0075, D 1.3*-50 = -65
    assert w.heading[0] == pytest.approx(math.radians(1.5 + 0.0075 - 65), rel=1e-3)


def test_follow_span_includes_side_sensors_unless_told_not_to():
    # the report's +-110 deg span is on the echo's bearing from the robot centre (ARIA's
    # currentReadingPolar): the +90 deg side transducer's echo at 0.5 m is inside it
    r = with_range(0, 0.5)
    w = make(Follow).update(obs(r))
    assert w is not None and w.heading[0] == pytest.approx(0.0, abs=1e-6)
    assert make(Follow, use_side=False).update(obs(r)) is None


def test_wander_drives_then_turns_by_parity():
    wd = make(Wander, seed=3)
    w = wd.update(obs())
    assert wd.state == "FORWARD" and w.vel[0] == pytest.approx(0.05)
    assert 0.5 <= wd.distance < 1.5
    # jump past the leg's end: the next tick starts a turn
    w = wd.update(obs(x=wd.distance + 0.01))
    assert wd.state in ("TURN_LEFT", "TURN_RIGHT")
    angle = abs(w.heading[0])
    assert math.radians(20) - 1e-9 <= angle < math.radians(160)
    deg = round(math.degrees(angle))
    assert (wd.state == "TURN_RIGHT") == (deg % 2 == 1)  # odd right, even left
    assert w.vel[0] == 0.0
    # reach the target heading: the turn completes and a new leg starts
    w = wd.update(obs(x=wd.distance + 0.01, theta=wd.target))
    assert wd.state == "FORWARD" and w.vel[0] > 0


def test_wander_is_repeatable_with_a_seed():
    a, b = make(Wander, seed=7), make(Wander, seed=7)
    assert [a.draw_angle() for _ in range(5)] == [b.draw_angle() for _ in range(5)]
    assert a.distance == b.distance


def test_follow_span_is_the_echo_bearing_rear_side_in_130_out():
    # rear +90 deg transducer (index 15, 0.157 m behind the centre): echo at 0.5 m from the
    # body has a bearing of ~101 deg, inside +-110; the +130 deg one (index 14) never is
    f = make(Follow)
    w = f.update(obs(with_range(15, 0.5)))
    assert w is not None and f.side == 1
    assert make(Follow).update(obs(with_range(14, 0.5))) is None


def test_follow_smooth_averages_the_distance_before_the_pid():
    f = make(Follow, smooth=2)
    f.update(obs(with_range(1, 0.6)))  # mean 0.6: e = 100
    w = f.update(obs(with_range(1, 0.7)))  # mean 0.65: e = 150, D = 1.3 * 50 = 65
    p, i = 0.03 * 150, 0.00005 * 250
    assert w.heading[0] == pytest.approx(math.radians(p + i + 65), rel=1e-3)
    raw = make(Follow)
    raw.update(obs(with_range(1, 0.6)))
    w = raw.update(obs(with_range(1, 0.7)))  # e = 200, D = 130 -> clamped to 90 deg
    assert w.heading[0] == pytest.approx(math.radians(90.0))
