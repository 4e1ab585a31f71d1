"""The pure Simulator under faults: run epochs, reset, teleport checks, always-sendable Truth."""

import math

import numpy as np
import pytest
from brooks.services.sim import simulator as simmod
from brooks.services.sim.simulator import CLEARANCE_MAX, SimConfig, Simulator, TeleportError

from brooks.codec import decode, encode
from brooks.mapfile import MapData, load_map
from brooks.messages import Command, Truth
from brooks.robots import PEOPLEBOT

# A 6 x 10 m box (x -5..1, y -5..5); the robot starts at the origin facing +x.
BOX = MapData("box", lines=[(1, -5, 1, 5), (-5, -5, -5, 5), (-5, 5, 1, 5), (-5, -5, 1, -5)])
R = PEOPLEBOT.radius


def sim(epoch=None, **kw):
    return Simulator(BOX, SimConfig(start=(0.0, 0.0, 0.0), **kw), epoch=epoch)


def test_epoch_is_stamped_on_every_sensor_message():
    s = sim(epoch=1234)
    assert s.epoch == 1234
    assert s.odom("r0").epoch == s.sonar("r0").epoch == s.truth("r0").epoch == 1234
    s.step([Command(robot="r0", tick=0, t=0.0, v=0.3)])
    assert s.odom("r0").epoch == s.sonar("r0").epoch == s.truth("r0").epoch == 1234


def test_a_drawn_epoch_is_positive_and_fits_the_codec():
    epochs = {sim().epoch for _ in range(20)}
    assert all(1 <= e <= 2**31 for e in epochs)
    assert len(epochs) > 1  # drawn, not a constant


def test_every_reset_starts_a_new_epoch():
    s = sim(epoch=7)
    seen = [s.epoch]
    for _ in range(5):
        s.reset()
        seen.append(s.epoch)
    assert len(set(seen)) == len(seen)
    s.reset(epoch=99)
    assert s.epoch == 99 and s.truth("r0").epoch == 99


def test_a_new_epoch_never_repeats_the_old_one(monkeypatch):
    draws = iter([41, 41, 5])  # randbits(31) + 1: 42, 42, then 6
    monkeypatch.setattr(simmod.secrets, "randbits", lambda _bits: next(draws))
    assert simmod.new_epoch(42) == 6


@pytest.mark.parametrize("bad", [0, -1, 2**53 + 1, 1.5, True])
def test_a_given_epoch_must_be_a_valid_mark(bad):
    with pytest.raises(ValueError):
        sim(epoch=bad)


def trace(s, ticks=30):
    rows = []
    for k in range(ticks):
        s.step([Command(robot="r0", tick=k, t=k * 0.1, v=0.4, rot_vel=0.5 * math.sin(k / 4))])
        o, so, tr = s.odom("r0"), s.sonar("r0"), s.truth("r0")
        rows.append((o.x, o.y, o.theta, o.left_ticks, tuple(so.ranges), tr.x, tr.y, tr.clearance))
    return rows


def test_the_epoch_changes_no_random_draw():
    """Same seed, different epochs, and the same seed after a reset: the same run."""
    a, b = sim(epoch=1, seed=3), sim(epoch=2, seed=3)
    first = trace(a)
    assert first == trace(b)
    a.reset()
    assert trace(a) == first
    assert first[-1][5] > 0.5  # it really drove


def test_reset_drops_every_robots_command():
    s = sim()
    s.step([Command(robot="r0", tick=0, t=0.0, v=0.5)])  # within its watchdog after this
    s.reset()
    for _ in range(3):
        s.step()  # no new command: nothing may drive on the old one
    tr = s.truth("r0")
    assert (tr.x, tr.y, tr.v) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "x,y,theta,reason",
    [
        (1e200, 0.0, 0.0, "outside the world"),
        (math.nan, 0.0, 0.0, "not finite"),
        (0.0, math.inf, 0.0, "not finite"),
        (0.0, 0.0, math.nan, "not finite"),
        (-50.0, -50.0, 0.0, "outside the world"),
        (1.0 + R + 0.01, 0.0, 0.0, "outside the world"),  # past the margin beyond the east wall
        (1.0 + R - 0.01, 0.0, 0.0, "overlaps an obstacle"),  # inside the margin: in the wall
        (1.0, 0.0, 0.0, "overlaps an obstacle"),  # on the wall
        (1.0 - R + 0.001, 0.0, 0.0, "overlaps an obstacle"),  # 1 mm into it
        (-3.0 + 0.1, 0.0, 0.0, "overlaps robot r1"),
    ],
)
def test_teleport_refuses_targets_the_world_cannot_take(x, y, theta, reason):
    s = Simulator(BOX, SimConfig(start=(0.0, 0.0, 0.0), robots=2))
    s.teleport("r1", -3.0, 0.0, 0.0)
    s.teleport("r0", -1.0, 2.0, 0.5)
    before = s.truth("r0"), s.sonar("r0"), s.rng.bit_generator.state
    with pytest.raises(TeleportError, match=reason):
        s.teleport("r0", x, y, theta)
    after = s.truth("r0"), s.sonar("r0"), s.rng.bit_generator.state
    assert after == before  # nothing moved, nothing was drawn


def test_teleport_takes_a_free_pose_and_wraps_the_heading():
    s = sim()
    assert s.teleport_problem("r0", 1.0 - R - 0.01, 0.0, 0.0) is None  # 1 cm off the wall
    s.teleport("r0", -2.0, 1.0, 1.0 + 4 * math.pi)
    tr = s.truth("r0")
    assert (tr.x, tr.y) == (-2.0, 1.0) and tr.theta == pytest.approx(1.0)
    assert 0.0 < tr.clearance < CLEARANCE_MAX
    with pytest.raises(TeleportError, match="unknown robot"):
        s.teleport("r9", 0.0, 0.0, 0.0)


def test_the_extent_includes_points_and_starts():
    data = MapData("pts", lines=[(0, 0, 2, 0)], points=[(1.0, 3.0), (-2.0, 1.0)])
    s = Simulator(data, SimConfig(start=(1.0, 1.0, 0.0)))
    assert s.extent == pytest.approx((-2.0 - R, 0.0 - R, 2.0 + R, 3.0 + R))
    arena = Simulator(load_map("arena"))
    assert arena.extent == pytest.approx((-R, -R, 8.0 + R, 6.0 + R))


def test_truth_is_sendable_with_nothing_to_measure_against():
    """An empty world and one robot: the distance is infinite; Truth carries CLEARANCE_MAX."""
    s = Simulator(MapData("empty"), SimConfig(start=(0.0, 0.0, 0.0)))
    s.step([Command(robot="r0", tick=0, t=0.0, v=0.5)])
    tr = s.truth("r0")
    assert tr.clearance == CLEARANCE_MAX
    assert decode(encode(tr), Truth) == tr
    assert np.isfinite(s.clearance()).all()
