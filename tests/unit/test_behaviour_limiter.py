"""The forward-speed limiter (ARIA's ArActionLimiterForwards in SI), alone and in the loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from brooks.services.arbiter.resolver import resolve
from brooks.services.behaviours.cruise import Cruise
from brooks.services.behaviours.limiter import Limiter
from brooks.services.sim.simulator import SimConfig, Simulator

from brooks.behaviour import Observation, load_behaviour, registered
from brooks.mapfile import load_map
from brooks.robots import PEOPLEBOT

INFO = PEOPLEBOT.info("r0")


def obs_with_wall_ahead(clearance: float) -> Observation:
    """The two front transducers (+-10 deg) echo at ``clearance`` m from the body."""
    hx, hy = np.asarray(INFO.sonar_x), np.asarray(INFO.sonar_y)
    heading = np.asarray(INFO.sonar_heading)
    ranges = np.full(16, INFO.max_range)
    reach = INFO.radius + clearance  # m from the centre
    for i in np.flatnonzero(np.abs(heading) < math.radians(15)):
        along = hx[i] * math.cos(heading[i]) + hy[i] * math.sin(heading[i])
        ranges[i] = -along + math.sqrt(along**2 - hx[i] ** 2 - hy[i] ** 2 + reach**2)
    return Observation(
        tick=1,
        t=0.1,
        ranges=ranges,
        sonar_x=hx,
        sonar_y=hy,
        sonar_heading=heading,
        max_range=INFO.max_range,
    )


def limiter() -> Limiter:
    b = Limiter()
    b.setup(INFO)
    b.initialise()
    return b


def test_aria_defaults_in_si_and_registered():
    b = Limiter()
    assert (b.stop_distance, b.slow_distance, b.slow_speed, b.width_ratio) == (0.25, 1.0, 0.2, 1.0)
    assert "limiter" in registered() and load_behaviour("limiter") is Limiter
    assert not Limiter.required and Limiter().priority == 80


@pytest.mark.parametrize(
    "clearance, state, max_vel",
    [(3.0, "CLEAR", None), (0.99, "SLOW", 0.1973), (0.625, "SLOW", 0.1), (0.2, "STOP", 0.0)],
)
def test_max_vel_ramps_from_slow_distance_to_stop_distance(clearance, state, max_vel):
    b = limiter()
    wish = b.update(obs_with_wall_ahead(clearance))
    assert b.state == state
    if max_vel is None:
        assert wish is None
    else:
        assert wish.max_vel[0] == pytest.approx(max_vel, abs=1e-3)
        assert (wish.vel, wish.heading, wish.rot_vel) == (None, None, None)  # limits only


def test_echo_beside_the_box_does_not_limit():
    o = obs_with_wall_ahead(3.0)
    side = int(np.argmin(np.abs(o.sonar_heading - math.pi / 2)))
    o.ranges[side] = 0.25  # a wall 0.05 m beside the body, not in its path
    assert limiter().update(o) is None


def test_limit_binds_a_higher_priority_motion():
    b = limiter()
    w = b.update(obs_with_wall_ahead(0.625)).to_desire("r0", "limiter", 1, 0.1, 80, b.state)
    fast = Cruise(vel=0.5)
    c = fast.update(obs_with_wall_ahead(0.625)).to_desire("r0", "cruise", 1, 0.1, 90, "CRUISE")
    assert resolve([w, c]).v == pytest.approx(0.1, abs=1e-3)


def test_bad_parameters():
    with pytest.raises(ValueError):
        Limiter(stop_distance=1.0, slow_distance=0.5)


def test_cruise_into_a_wall_with_limiter_stops_short_without_avoid():
    """In-process loop (Simulator + resolver), seed 1: cruise at 0.2 m/s from (2.5, 3.0)
    straight at the arena's box (its face at x = 4.5), limiter beside it, no avoid."""
    sim = Simulator(load_map("arena"), SimConfig(seed=1, start=(2.5, 3.0, 0.0)))
    info = sim.robot_info("r0")
    behaviours = [Cruise(), Limiter()]
    for b in behaviours:
        b.setup(info)
        b.initialise()
    collided, states = 0, set()
    for _ in range(600):  # 60 s: without the limiter it reaches the box in ~9 s
        obs = Observation.from_messages(info, sim.odom("r0"), sim.sonar("r0"))
        desires = []
        for b in behaviours:
            wish = b.update(obs)
            if wish is not None:
                desires.append(wish.to_desire("r0", b.name, obs.tick, obs.t, b.priority, b.state))
        sim.step([resolve(desires).command("r0", obs.tick, obs.t)])
        collided += sim.truth("r0").collided
        states.add(behaviours[1].state)
    truth = sim.truth("r0")
    assert collided == 0
    assert abs(truth.v) < 1e-3  # it stopped
    assert 0.15 < truth.clearance < 0.35, truth.clearance  # short of the box, near 0.25 m
    assert 4.5 - truth.x - info.radius > 0.15
    assert {"CLEAR", "SLOW", "STOP"} <= states
