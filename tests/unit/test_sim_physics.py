"""Simulator physics: ramps, limits, heading control, collisions and stall, the watchdog."""

import math

import pytest
from brooks.services.sim.robot import heading_rate, ramp
from brooks.services.sim.simulator import SimConfig, Simulator

from brooks.mapfile import MapData
from brooks.messages import Command
from brooks.robots import PEOPLEBOT

# A 6 x 10 m box; the robot starts at the origin facing +x, the east wall at x = 1 m.
BOX = MapData("box", lines=[(1, -5, 1, 5), (-5, -5, -5, 5), (-5, 5, 1, 5), (-5, -5, 1, -5)])


def sim(start=(0.0, 0.0, 0.0), **kw):
    return Simulator(BOX, SimConfig(start=start, odom_error=0.0, **kw))


def drive(s, ticks, v=0.0, heading=None, rot_vel=None):
    for _ in range(ticks):
        s.step([Command(robot="r0", tick=s.tick, t=s.t, v=v, heading=heading, rot_vel=rot_vel)])


def test_ramp_uses_accel_up_and_decel_down():
    assert ramp(0.0, 1.0, 0.3, 0.6, 0.1) == pytest.approx(0.03)
    assert ramp(0.5, 0.0, 0.3, 0.6, 0.1) == pytest.approx(0.44)
    assert ramp(0.5, -0.5, 0.3, 0.6, 0.1) == pytest.approx(0.44)  # reversing slows first
    assert ramp(0.49, 0.5, 0.3, 0.6, 0.1) == 0.5


def test_heading_rate_is_capped_and_slows_near_target():
    assert heading_rate(3.0, 1.74, 1.74, 0.01) == pytest.approx(1.74)
    assert heading_rate(-0.01, 1.74, 1.74, 0.01) == pytest.approx(-math.sqrt(2 * 1.74 * 0.01))
    assert heading_rate(0.0, 1.74, 1.74, 0.01) == 0.0


def test_straight_drive_distance_matches_the_ramp():
    # Facing the west wall 5 m away: 5 s at 0.5 m/s.
    s = sim(start=(0.0, 0.0, math.pi))
    drive(s, 50, v=0.5)
    # ramp 0.5 / 0.3 = 1.667 s covering 0.417 m, then 3.333 s at 0.5 m/s: 2.083 m
    tr = s.truth("r0")
    assert -tr.x == pytest.approx(0.5**2 / (2 * 0.3) + 0.5 * (5.0 - 0.5 / 0.3), abs=0.01)
    assert tr.v == pytest.approx(0.5, abs=1e-6)
    assert abs(tr.y) < 1e-6 and not tr.collided


def test_forward_speed_is_limited_to_the_model():
    s = sim(start=(-4.0, 0.0, 0.0))
    drive(s, 40, v=3.0)  # inside the absurd limit, beyond PeopleBot's 0.75 m/s
    assert s.truth("r0").v == pytest.approx(PEOPLEBOT.max_vel, abs=1e-6)


def test_rotation_velocity_is_limited_and_turns_the_robot():
    s = sim()
    drive(s, 20, rot_vel=5.0)  # clamped to 1.74 rad/s
    tr = s.truth("r0")
    assert tr.w == pytest.approx(PEOPLEBOT.max_rot_vel, abs=1e-6)
    # ramp 1 s covering 0.87 rad, then 1 s at 1.74 rad/s: 2.61 rad in total
    turned = 0.5 * 1.74 * 1.0 + 1.74 * 1.0
    assert tr.theta == pytest.approx(turned, abs=0.02)


def test_heading_command_turns_to_the_target_and_stops():
    # As ARIA does, each tick re-sends the heading change still to go.
    s = sim()
    s.step([Command(robot="r0", tick=0, t=0.0, v=0.0, heading=math.pi / 2)])
    for _ in range(30):
        err = math.pi / 2 - s.truth("r0").theta
        s.step([Command(robot="r0", tick=s.tick, t=s.t, v=0.0, heading=err)])
    tr = s.truth("r0")
    assert tr.theta == pytest.approx(math.pi / 2, abs=0.005)
    assert abs(tr.w) < 0.01


def test_collision_stops_dead_and_stalls():
    s = sim()
    drive(s, 40, v=0.5)
    tr, od = s.truth("r0"), s.odom("r0")
    assert tr.collided and od.stall
    assert abs(tr.v) < 0.01
    assert tr.x == pytest.approx(1.0 - PEOPLEBOT.radius, abs=0.005)
    assert tr.clearance == pytest.approx(0.0, abs=0.005)
    drive(s, 10, v=-0.3)  # backing away is free: no stall
    assert not s.odom("r0").stall and s.truth("r0").x < 1.0 - PEOPLEBOT.radius - 0.05


def test_watchdog_ramps_a_silent_robot_to_a_stop():
    s = sim(start=(-4.0, 0.0, 0.0))
    drive(s, 20, v=0.5)
    assert s.truth("r0").v == pytest.approx(0.5)
    for _ in range(4):  # 0.4 s without a command: still driving
        s.step()
    assert s.truth("r0").v == pytest.approx(0.5)
    for _ in range(12):  # past 0.5 s: decel 0.6 m/s^2 stops it within 0.9 s
        s.step()
    assert s.truth("r0").v == 0.0


def test_watchdog_events_say_when_it_holds_and_releases_a_robot():
    """The simulator records each change: released by the first command, held 5 ticks after
    the newest, released again by the next; the service logs them (docs/simulator.md)."""
    s = sim(start=(-4.0, 0.0, 0.0))
    assert s.robots["r0"].held and s.watchdog_events == []
    drive(s, 3, v=0.5)
    for _ in range(8):
        s.step()
    drive(s, 1, v=0.5)
    assert s.watchdog_events == [("r0", False, 0), ("r0", True, 7), ("r0", False, 11)]
    assert not s.robots["r0"].held


def test_bad_commands_never_move_the_robot():
    s = sim()
    cmd = Command(robot="r0", tick=0, t=0.0, v=0.5)
    object.__setattr__(cmd, "v", float("nan"))  # forged past the codec's checks
    assert not s.command(cmd)
    assert not s.command(Command(robot="r7", tick=0, t=0.0, v=0.5))
    s.step()
    assert s.rejected == 2 and s.truth("r0").x == 0.0


def test_teleport_and_reset():
    s = sim()
    drive(s, 10, v=0.5)
    s.teleport("r0", -2.0, 1.0, 1.0)
    tr = s.truth("r0")
    assert (tr.x, tr.y, tr.theta, tr.v) == (-2.0, 1.0, 1.0, 0.0)
    s.step()
    assert s.truth("r0").x == pytest.approx(-2.0)  # the old command died with the teleport
    s.reset()
    assert s.tick == 0 and s.truth("r0").x == 0.0 and s.odom("r0").left_ticks == 0


def test_robots_collide_with_each_other():
    s = Simulator(BOX, SimConfig(start=(-3.0, 0.0, 0.0), robots=2, odom_error=0.0))
    s.teleport("r1", -3.0 + 2 * PEOPLEBOT.radius + 0.3, 0.0, math.pi)
    for _ in range(30):
        s.step([Command(robot="r0", tick=s.tick, t=s.t, v=0.3)])
    assert s.truth("r0").collided and s.odom("r0").stall
    assert s.truth("r0").clearance == pytest.approx(0.0, abs=0.01)


def test_free_space_shortcut_matches_pymunk(monkeypatch):
    def final_pose():
        s = sim(start=(-3.0, 0.0, 0.0))
        drive(s, 20, v=0.4, rot_vel=0.5)
        drive(s, 10, v=0.2, heading=-1.0)
        return s.truth("r0")

    fast = final_pose()
    monkeypatch.setattr("brooks.services.sim.simulator.FREE_MARGIN", 1e9)  # always step pymunk
    slow = final_pose()
    assert (fast.x, fast.y, fast.theta) == pytest.approx((slow.x, slow.y, slow.theta), abs=1e-9)
    assert fast.x != -3.0
