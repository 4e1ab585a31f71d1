"""Odometry: the uniform +-0.75 % error model, encoder ticks, seeded repeatability."""

import math

import numpy as np
import pytest
from brooks.services.sim.robot import Odometry
from brooks.services.sim.simulator import SimConfig, Simulator

from brooks.mapfile import MapData
from brooks.messages import Command
from brooks.robots import PEOPLEBOT

OPEN = MapData("open", lines=[(-50, -50, 50, -50)])


def test_error_is_uniform_within_the_fraction():
    odo = Odometry(PEOPLEBOT, 0.0, 0.0, 0.0, 0.0075)
    rng = np.random.default_rng(1)
    ratios = []
    for _ in range(4000):
        x0 = odo.x
        odo.update(0.05, 0.0, 0.1, rng)
        ratios.append((odo.x - x0) / 0.05 - 1.0)
    ratios = np.array(ratios)
    assert ratios.min() >= -0.0075 - 1e-12 and ratios.max() <= 0.0075 + 1e-12
    assert abs(ratios.mean()) < 0.0005  # centred
    assert ratios.std() == pytest.approx(0.0075 / math.sqrt(3), rel=0.05)  # uniform's spread


def test_turn_error_and_encoder_ticks():
    odo = Odometry(PEOPLEBOT, 0.0, 0.0, 0.0, 0.0)
    odo.update(0.0, math.pi / 2, 1.0, np.random.default_rng(0))
    half = math.pi / 2 * PEOPLEBOT.wheelbase / 2
    left, right = odo.ticks
    assert right == round(half / PEOPLEBOT.metres_per_tick) == -left
    assert odo.theta == pytest.approx(math.pi / 2)


def test_odometry_drifts_from_truth_but_stays_close_and_repeats():
    def run(seed):
        s = Simulator(OPEN, SimConfig(start=(0.0, 0.0, 0.0), seed=seed))
        for _ in range(100):
            s.step([Command(robot="r0", tick=s.tick, t=s.t, v=0.5, rot_vel=0.3)])
        return s.odom("r0"), s.truth("r0")

    (o1, t1), (o2, _), (o3, _) = run(5), run(5), run(6)
    assert (o1.x, o1.y, o1.theta) == (o2.x, o2.y, o2.theta)
    assert (o1.x, o1.y) != (o3.x, o3.y)
    err = math.hypot(o1.x - t1.x, o1.y - t1.y)
    assert 0.0 < err < 0.0075 * 5.0 * 2  # well within 0.75 % of distance plus heading drift
    assert o1.left_ticks < o1.right_ticks  # turning left


def test_zero_error_tracks_truth():
    s = Simulator(OPEN, SimConfig(start=(0.0, 0.0, 0.0), odom_error=0.0))
    for _ in range(50):
        s.step([Command(robot="r0", tick=s.tick, t=s.t, v=0.4, rot_vel=0.2)])
    o, t = s.odom("r0"), s.truth("r0")
    assert o.x == pytest.approx(t.x, abs=1e-3) and o.y == pytest.approx(t.y, abs=1e-3)
    assert o.theta == pytest.approx(t.theta, abs=1e-9)
