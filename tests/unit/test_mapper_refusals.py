"""The mapper refuses what cannot be true: ticks from another run or far ahead, duplicates,
wheel jumps beyond max_vel, points and grid cells outside the world, and a flood of sweeps
waiting for odometry. Each refusal is counted and reported (issue 9, "the mapper believes
anything")."""

import math
import tracemalloc

import numpy as np
import pytest
from brooks.services.mapper.core import MAX_WAITING, Mapper, MapperOptions
from brooks.services.mapper.grid import OccupancyGrid
from brooks.services.mapper.guard import MARGIN, WheelLimit
from brooks.services.mapper.odometry import RESYNC

from brooks.messages import MapLines, MapPoints, Odom, Pose, Sonar, WorldInfo
from brooks.robots import PEOPLEBOT as M
from brooks.ticks import TickGate
from tests.unit.test_mapper_core import info

PER_M = M.ticks_per_rev / (2 * math.pi * M.wheel_radius)
STEP = 0.05  # m a tick: 0.5 m/s, under the PeopleBot's 0.75
START = (1.0, 2.0, 0.0)  # info()'s start pose


def odom(tick, metres, epoch=7, right=None, robot="r0"):
    left = round(metres * PER_M)
    right = left if right is None else round(right * PER_M)
    return Odom(robot, tick, tick * 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, left, right, False, epoch)


def sonar(tick, epoch=7, n=16, robot="r0"):
    """Transducers 0 and 15 (+-90 degrees) see walls 0.864 m off each side."""
    ranges = [5.0] * n
    ranges[0] = ranges[-1] = 0.864
    return Sonar(robot, tick, tick * 0.1, ranges, 5.0, epoch)


def box_world(x0=-1.0, y0=0.0, x1=12.0, y1=4.0):
    walls = [x0, y0, x1, y0, x1, y0, x1, y1, x1, y1, x0, y1, x0, y1, x0, y0]
    return WorldInfo("box", walls, [], ["r0"], 0.1, "lockstep")


def frozen_gate() -> TickGate:
    """A gate whose clock stands still: never quiet, whatever the machine's load."""
    return TickGate(clock=lambda: 0.0)


class Refusals(list):
    """A ``reject`` callback that keeps ``(message, reason)``."""

    def __call__(self, msg, why):
        self.append((msg, why))


def mapper(grid=False, world=None, gate=None, **opts):
    refusals = Refusals()
    options = MapperOptions(batch=2, every=1, line_every=1, grid=grid, **opts)
    return Mapper(info(), options, world or box_world(), reject=refusals, gate=gate), refusals


def drive(mp, ticks, epoch=7, first=0, metres0=0.0):
    out = []
    for k in ticks:
        out += mp.on_odom(odom(k, metres0 + STEP * (k - first), epoch))
        out += mp.on_sonar(sonar(k, epoch))
    return out


def test_a_far_future_odom_is_refused_and_dead_reckoning_goes_on():
    """Found: one Odom at tick + 10**6 sent dead reckoning back to the start pose."""
    mp, refusals = mapper()
    drive(mp, range(20))
    assert mp.on_odom(odom(19 + 10**6, 0.0)) == []
    out = mp.on_odom(odom(20, STEP * 20))
    assert mp.refused["ahead"] == 1 and len(refusals) == 1
    assert refusals[0][0].tick == 19 + 10**6 and "ahead" in refusals[0][1]
    assert out[0].x == pytest.approx(START[0] + STEP * 20, abs=1e-5)  # not back at the start
    assert mp.lines_due() is not None  # lines still come (lines_due uses the mapper's tick)


def test_a_new_epoch_restarts_at_the_start_pose_and_keeps_the_map():
    mp, refusals = mapper()
    before = drive(mp, range(60))
    points = len(mp.snapshot().xy)
    assert points and all(m.epoch == 7 for m in before)
    assert mp.snapshot().epoch == 7
    out = drive(mp, range(10), epoch=9)  # a reset: tick 0 again, encoders from 0
    poses = [m for m in out if isinstance(m, Pose)]
    assert (poses[0].x, poses[0].y, poses[0].theta) == START  # exactly
    assert poses[-1].x == pytest.approx(START[0] + STEP * 9, abs=1e-5)
    assert all(m.epoch == 9 for m in out)
    batches = [m for m in out if isinstance(m, MapPoints)]
    assert batches and batches[0].seq == before[-1].seq + 1  # no freeze, no gap in seq
    assert len(mp.snapshot().xy) > points  # the old map is kept and grows
    assert mp.snapshot().epoch == 9 and mp.lines_due().epoch == 9
    assert isinstance(mp.lines_due(100, 10.0), (MapLines, type(None)))
    assert mp.on_odom(odom(60, STEP * 60, epoch=7)) == []  # late, from before the reset
    assert mp.refused["old"] == 1 and "old" in refusals[-1][1]
    assert mp.resets == 1


def test_a_forged_epoch_costs_a_pause_not_the_pose():
    now = [0.0]
    mp, _ = mapper(gate=TickGate(clock=lambda: now[0]))
    drive(mp, range(60))
    mp.on_odom(odom(0, 0.0, epoch=99))  # forged: looks like a reset
    assert mp.on_odom(odom(60, STEP * 60)) == []  # the real run is "old" for a while
    assert mp.refused["old"] == 1
    now[0] += 2.0  # the gate's quiet rule: the running simulation is believed again
    out = mp.on_odom(odom(70, STEP * 70))
    resumed = START[0] + STEP * 70  # not restarted at the start pose
    assert out[0].x == pytest.approx(resumed, abs=1e-5)


def test_duplicate_stale_foreign_and_misshapen_messages_are_refused():
    mp, refusals = mapper()
    drive(mp, range(10))
    assert mp.on_odom(odom(9, STEP * 9)) == []
    assert mp.on_odom(odom(5, STEP * 5)) == []
    assert mp.on_sonar(sonar(9)) == []
    assert mp.on_odom(odom(10, STEP * 10, robot="r1")) == []
    assert mp.on_sonar(sonar(10, n=64)) == []
    assert dict(mp.refused) == {"duplicate": 2, "stale": 1, "robot": 1, "shape": 1}
    assert len(refusals) == 5
    assert mp.on_odom(odom(10, STEP * 10))[0].x == pytest.approx(START[0] + STEP * 10, abs=1e-5)


def test_wheel_jumps_are_refused_and_the_grid_does_not_grow():
    """Found: four +-200 m wheel jumps grew the grid from 358x365 to 6,743x7,175 cells."""
    mp, refusals = mapper(grid=True)
    drive(mp, range(30))
    shape, pose = mp.gridpts.grid.shape, mp.dr.pose
    for k, jump in zip(range(30, 34), (200.0, -200.0, 200.0, -200.0), strict=True):
        assert mp.on_odom(odom(k, STEP * 29 + jump)) == []
        mp.on_sonar(sonar(k))
    assert mp.refused["implausible"] == 4 and "wheel jump" in refusals[-1][1]
    assert mp.dr.pose == pose and mp.gridpts.grid.shape == shape
    out = mp.on_odom(odom(34, STEP * 34))  # the real run goes on over the gap
    assert out[0].x == pytest.approx(START[0] + STEP * 34, abs=1e-5) and mp.resyncs == 0


def test_a_jump_that_stays_re_anchors_the_encoders_without_moving_the_pose():
    mp, _ = mapper()
    drive(mp, range(10))
    pose = mp.dr.pose
    for k in range(10, 10 + RESYNC):  # the encoders now read 500 m more, and keep counting
        mp.on_odom(odom(k, 500.0 + STEP * k))
    assert mp.refused["implausible"] == RESYNC - 1 and mp.resyncs == 1
    assert mp.dr.pose == pose
    out = mp.on_odom(odom(10 + RESYNC, 500.0 + STEP * (10 + RESYNC)))
    assert out[0].x == pytest.approx(pose[0] + STEP, abs=1e-5)


def test_the_wheel_limit_is_max_speed_times_the_gap_with_its_margin():
    lim = WheelLimit(info(), 0.1)
    fastest = M.max_vel + M.max_rot_vel * M.wheelbase / 2  # m/s of one wheel
    for gap in (1, 3, 50):
        most = MARGIN * fastest * 0.1 * gap  # m
        assert lim.plausible(round(0.99 * most * PER_M), 0, gap)
        assert not lim.plausible(round(1.02 * most * PER_M + 0.01 * PER_M), 0, gap)
    mp, _ = mapper()  # full speed ahead and a full-speed turn are believed
    for k in range(40):
        v = M.max_vel * 0.1 * k
        w = M.max_rot_vel * M.wheelbase / 2 * 0.1 * k
        assert mp.on_odom(odom(k, v - w, right=v + w))
    assert not mp.refused


@pytest.mark.parametrize("grid", [False, True])
def test_points_and_grid_stay_inside_the_world(grid):
    world = box_world(0.0, 0.0, 2.0, 4.0)  # start (1, 2); extent [-5, 7] x [-5, 9] m
    mp, _ = mapper(grid=grid, world=world)
    drive(mp, range(300))  # dead reckoning runs 15 m along x, out of the world
    (lo_x, lo_y), (hi_x, hi_y) = mp.extent.bounds
    xy = np.asarray(mp.snapshot().xy).reshape(-1, 2)
    assert len(xy) and xy[:, 0].max() <= hi_x and xy[:, 0].min() >= lo_x
    if not grid:
        assert mp.outside > 0  # the echoes past x = 7 m
        return
    assert mp.gridpts.rejected > 0  # the grid holds nothing there: its echoes are rejected
    g = mp.gridpts.grid
    ny, nx = g.shape
    assert g.x0 >= lo_x - g.res and g.x0 + nx * g.res <= hi_x + 2 * g.res
    assert g.y0 >= lo_y - g.res and g.y0 + ny * g.res <= hi_y + 2 * g.res


def test_the_grid_never_grows_beyond_its_bounds_or_cap():
    g = OccupancyGrid(res=0.05, bounds=((0.0, 0.0), (10.0, 10.0)))
    g.update([(5.0, 5.0)], [0.0], [2.0], 5.0)
    g.update([(5000.0, -300.0)], [0.0], [2.0], 5.0)  # far outside: nothing beyond the bounds
    ny, nx = g.shape
    assert nx * g.res <= 10.0 + 2 * g.res and ny * g.res <= 10.0 + 2 * g.res
    capped = OccupancyGrid(res=0.05, max_cells=100_000)
    capped.update([(0.0, 0.0)], [0.0], [2.0], 5.0)
    shape = capped.shape
    capped.update([(400.0, 400.0)], [0.0], [2.0], 5.0)
    assert capped.shape == shape and capped.refused == 1


def test_sweeps_waiting_for_odometry_are_capped():
    """Found: 5,000 future-tick Sonars leaked 14 MB. (The gate's clock stands still: traced, the
    loop can take over the gate's quiet second on a loaded machine, which then believes a
    forged tick: seen once, 807 of 2,500 refused.)"""
    mp, _ = mapper(gate=frozen_gate())
    drive(mp, range(10))
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    for k in range(2500):
        mp.on_sonar(sonar(10**6 + k))  # far ahead: refused at once
    for k in range(2500):
        mp.on_sonar(sonar(10 + 40 * (k + 1)))  # each within the gate's reach of the last
    grown = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert mp.refused["ahead"] == 2500
    assert len(mp._sonar) <= MAX_WAITING and mp.unpaired >= 2500 - MAX_WAITING
    print(f"memory after 5,000 hostile sweeps: +{grown / 1e6:.2f} MB")
    assert grown < 3e6
    assert mp.on_odom(odom(10, STEP * 10))[0].x == pytest.approx(
        START[0] + STEP * 10, abs=1e-5
    )  # still mapping


def test_the_integration_tests_bursts_leave_nothing_behind():
    """The burst of test_mapper_faults' hostile test (a far-future odometry, four +-200 m wheel
    jumps, 5,000 future sweeps, the real odometry repeated), five times between real ticks:
    the mapper's Python memory after the fifth is what it was after the first (that test reads
    RSS, which also holds what the allocator keeps; this counts live objects only). Refusals
    are counted, not kept, as the service's ``Inbox.reject`` does."""
    options = MapperOptions(batch=2, every=1, line_every=1)
    mp = Mapper(info(), options, box_world(), reject=lambda msg, why: None, gate=frozen_gate())
    drive(mp, range(10))
    traced = []
    tracemalloc.start()
    for rnd in range(5):
        first = 10 + 20 * rnd
        last = odom(first - 1, STEP * (first - 1))
        mp.on_odom(last)  # the real odometry again: a duplicate, refused
        mp.on_odom(odom(last.tick + 10**6, STEP * last.tick))
        for k, jump in enumerate((200.0, -200.0, 200.0, -200.0)):
            mp.on_odom(odom(last.tick + 1 + k, STEP * last.tick + jump, right=STEP * last.tick))
        for k in range(5000):
            if k % 250 == 0:
                mp.on_odom(last)
            mp.on_sonar(sonar(last.tick + 10**6 + k))
        drive(mp, range(first, first + 20))
        traced.append(tracemalloc.get_traced_memory()[0])
    tracemalloc.stop()
    assert mp.refused["ahead"] == 5 * 5001 and mp.refused["implausible"] == 5 * 4
    print(f"traced memory after each burst: {traced} bytes")
    assert traced[-1] - traced[0] < 200_000  # 80 real ticks mapped between them; a leak: MBs


def test_a_future_tick_believed_after_a_quiet_spell_does_not_freeze_the_mapper():
    """The gate believes anything after a quiet second (a paused simulation): a forged future
    odometry then wins, and the real run looks stale. RESYNC stale ticks in a row bring it back
    to the dead reckoning from before the jump."""
    now = [0.0]
    mp, _ = mapper(gate=TickGate(clock=lambda: now[0]))
    drive(mp, range(60))
    now[0] += 5.0  # paused
    assert mp.on_odom(odom(10**6, STEP * 59))  # believed: same encoders, no motion
    now[0] += 0.1
    for k in range(60, 60 + RESYNC - 1):  # resumed: the real ticks are refused as stale
        assert mp.on_odom(odom(k, STEP * k)) == []
    out = drive(mp, range(60 + RESYNC - 1, 80), first=0)
    poses = [m for m in out if isinstance(m, Pose)]
    assert poses[0].tick == 60 + RESYNC - 1 and poses[-1].tick == 79
    assert poses[-1].x == pytest.approx(START[0] + STEP * 79, abs=1e-5)
    assert mp.refused["stale"] == RESYNC - 1 and mp.resyncs == 1
    assert any(isinstance(m, MapPoints) for m in out)  # sweeps pair again


def test_a_long_gap_cannot_carry_the_pose_out_of_the_world():
    """After a quiet spell a big tick gap allows a long way; the world's extent still holds."""
    now = [0.0]
    mp, _ = mapper(gate=TickGate(clock=lambda: now[0]))
    drive(mp, range(10))
    pose = mp.dr.pose
    now[0] += 5.0
    assert mp.on_odom(odom(10**6, STEP * 9 + 200.0)) == []  # 200 m: plausible for the gap
    assert mp.refused["implausible"] == 1 and mp.dr.pose == pose
    assert mp.on_odom(odom(10, STEP * 10))[0].x == pytest.approx(START[0] + STEP * 10, abs=1e-5)
