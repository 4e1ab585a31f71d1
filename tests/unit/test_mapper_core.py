"""The mapper's transport-free core: pairing odom and sonar by tick, poses, batches, lines."""

import math

import numpy as np
import pytest
from brooks.services.mapper.core import PAIR_WINDOW, Mapper, MapperOptions

from brooks.messages import MapLines, MapPoints, Odom, Pose, RobotInfo, Sonar
from brooks.robots import PEOPLEBOT as M

PER_M = M.ticks_per_rev / (2 * math.pi * M.wheel_radius)


def info():
    return RobotInfo(
        "r0",
        M.name,
        M.radius,
        M.wheelbase,
        M.wheel_radius,
        M.ticks_per_rev,
        M.max_vel,
        M.max_rot_vel,
        [s[0] for s in M.sonar],
        [s[1] for s in M.sonar],
        [s[2] for s in M.sonar],
        5.0,
        1.0,
        2.0,
        0.0,
    )


def odom(tick, metres):
    t = round(metres * PER_M)
    return Odom("r0", tick, tick * 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, t, t, False)


def sonar(tick, wall_y=1.0):
    """Transducer 0 faces +y from (0.069, 0.136): an echo from a wall at y = wall_y (robot at y=2
    facing +x, so the wall is at y = 2 + wall_y)."""
    ranges = [5.0] * 16
    ranges[0] = ranges[15] = wall_y - 0.136
    ranges[1] = (wall_y - 0.119) / math.sin(math.radians(50))
    return Sonar("r0", tick, tick * 0.1, ranges, 5.0)


def test_pose_every_tick_and_points_paired_by_tick():
    mp = Mapper(info(), MapperOptions(batch=3, every=1, line_every=1, grid=False))
    out = mp.on_sonar(sonar(0))  # sonar first: waits for its odometry
    assert out == []
    out = mp.on_odom(odom(0, 0.0))
    assert isinstance(out[0], Pose) and (out[0].x, out[0].y) == (1.0, 2.0)
    batches = [m for m in out if isinstance(m, MapPoints)]
    assert len(batches) == 1 and batches[0].seq == 0 and batches[0].tick == 0
    ys = batches[0].xy[1::2]
    assert all(abs(y - 3.0) < 1e-9 for y in ys)  # all three hit the wall at y = 3
    msgs = []
    for k in range(1, 40):
        msgs += mp.on_odom(odom(k, 0.05 * k))
        msgs += mp.on_sonar(sonar(k))
    poses = [m for m in msgs if isinstance(m, Pose)]
    assert [p.tick for p in poses] == list(range(1, 40))
    assert abs(poses[-1].x - (1.0 + 0.05 * 39)) < 1e-5 and abs(poses[-1].y - 2.0) < 1e-9
    seqs = [m.seq for m in msgs if isinstance(m, MapPoints)]
    assert seqs == list(range(1, 40))
    lines = mp.lines_due(39, 3.9)
    assert isinstance(lines, MapLines) and len(lines.lines) == 4
    x1, y1, x2, y2 = lines.lines
    assert abs(y1 - 3.0) < 0.01 and abs(y2 - 3.0) < 0.01 and abs(x2 - x1) > 1.5
    assert mp.lines_due(40, 4.0) is None  # unchanged since
    snap = mp.snapshot()
    assert len(snap.xy) == 2 * 3 * 40 and snap.seq == 39 and snap.lines == lines.lines


def test_unpaired_sweeps_are_counted_and_reset_restarts():
    mp = Mapper(info(), MapperOptions(every=1))
    for k in range(0, PAIR_WINDOW + 20):
        mp.on_odom(odom(k, 0.0))
    mp.on_sonar(sonar(10))  # far too late: its pose has gone
    mp.on_odom(odom(PAIR_WINDOW + 20, 0.0))
    assert mp.unpaired == 1
    mp.on_odom(odom(5, 0.3))  # tick went back: a simulator reset
    assert mp.resets == 1 and mp.dr.pose == (1.0, 2.0, 0.0)


def test_grid_points_wait_lie_on_the_wall_and_are_what_is_published():
    mp = Mapper(info(), MapperOptions(batch=3, every=1, line_every=1))  # the grid is the default
    msgs = []
    for k in range(40):
        msgs += mp.on_sonar(sonar(k))
        msgs += mp.on_odom(odom(k, 0.05 * k))
    batches = [m for m in msgs if isinstance(m, MapPoints)]
    assert batches and batches[0].tick >= mp.gridpts.delay  # judged a few sweeps later
    assert [b.seq for b in batches] == list(range(len(batches)))
    ys = [y for b in batches for y in b.xy[1::2]]
    assert all(abs(y - 3.0) < 0.04 for y in ys)  # on the wall at y = 3 (within the arc's band)
    assert mp.gridpts.accepted == len(ys) + mp.batcher.pending  # the rest wait for a batch
    snap = mp.snapshot()
    assert snap.xy == [v for b in batches for v in b.xy]  # the snapshot is the published points
    lines = mp.lines_due(40, 4.0)
    assert isinstance(lines, MapLines) and len(lines.lines) == 4
    assert abs(lines.lines[1] - 3.0) < 0.03 and abs(lines.lines[3] - 3.0) < 0.03


BAD_FLAGS = (
    "--grid-res 0",
    "--grid-cone 180",
    "--grid-cone -5",
    "--grid-cone nan",
    "--max-range inf",  # the mapper's own checker let inf through; node.positive does not
    "--grid-res inf",
    "--batch 0",
    "--every x",
    "--robot a/b",
)


def test_cli_rejects_bad_flags():
    """Each bad flag exits 2 (argparse's error) before anything joins the bus."""
    from brooks.services.mapper.service import cli

    for flags in BAD_FLAGS:
        with pytest.raises(SystemExit) as exc:
            cli(flags.split())
        assert exc.value.code == 2, flags


def test_cli_flag_defaults_are_mapper_options(monkeypatch):
    """The flags' defaults are MapperOptions' own (one owner; the cone given in degrees)."""
    from brooks.services.mapper import service

    seen = {}
    monkeypatch.setattr(service.node, "run", lambda args, main, *a, **kw: seen.update(a=a, kw=kw))
    service.cli([])
    _bus_cfg, options = seen["a"]
    assert options == MapperOptions() and seen["kw"] == {"store_path": None}


def test_snapshot_tick_is_the_last_sweep_in_the_map():
    """A snapshot taken between tick N's odometry and its sonar must not claim tick N."""
    mp = Mapper(info(), MapperOptions(batch=3, every=1, line_every=1, grid=False))
    mp.on_odom(odom(0, 0.0))
    mp.on_sonar(sonar(0))
    mp.on_odom(odom(1, 0.05))
    assert mp.snapshot().tick == 0  # tick 1's sweep not mapped yet
    mp.on_sonar(sonar(1))
    assert mp.snapshot().tick == 1


def test_standing_still_adds_no_points():
    """The same pose sweep after sweep (the encoders do not move) with noisy ranges: the first
    sweep maps, the rest are skipped (counted in ``still``); moving again maps again."""
    rng = np.random.default_rng(3)
    for grid in (False, True):
        mp = Mapper(info(), MapperOptions(batch=3, every=1, grid=grid))
        points = []
        for k in range(60):
            d = np.array(sonar(k).ranges)
            d = np.where(d < 5.0, d + rng.normal(0, 0.01, 16), d)  # the cone sonar's noise
            noisy = Sonar("r0", k, k * 0.1, d.tolist(), 5.0)
            out = mp.on_odom(odom(k, 0.0 if k < 50 else 0.05 * (k - 49))) + mp.on_sonar(noisy)
            points.append(sum(len(m.xy) // 2 for m in out if isinstance(m, MapPoints)))
        assert mp.still == 49, grid  # sweeps 1..49 at the first sweep's pose
        assert sum(points[1:50]) == 0, grid
        assert sum(points[50:]) > 0, grid
