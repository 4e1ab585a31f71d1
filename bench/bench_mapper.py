"""Mapper figures: points per second through the point pipeline (seed's points and the grid's),
the occupancy grid's cost per sweep, line extraction at 10k and 100k points (full, and one
incremental batch), and map quality of one octagon lap in-process, for both sonar models.

    .venv/bin/python bench/bench_mapper.py

Targets: full extraction over 100k points under 50 ms (issue 14; wall clock, and the CPU time
beside it, which a loaded machine inflates less); an incremental update under 50 ms.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from brooks.services.mapper.core import Mapper, MapperOptions  # noqa: E402
from brooks.services.mapper.grid import GridPoints, OccupancyGrid  # noqa: E402
from brooks.services.mapper.ransac import LineMap  # noqa: E402

from brooks.mapfile import load_map  # noqa: E402
from brooks.mapmetrics import map_metrics  # noqa: E402
from brooks.messages import Command, Odom  # noqa: E402

WALLS = np.array(load_map("octagon").lines)


def synth(n, noise=0.01, outliers=0.05, seed=1):
    rng = np.random.default_rng(seed)
    length = np.hypot(WALLS[:, 2] - WALLS[:, 0], WALLS[:, 3] - WALLS[:, 1])
    k = rng.choice(len(WALLS), n, p=length / length.sum())
    u = rng.random(n)
    p = WALLS[k, :2] + u[:, None] * (WALLS[k, 2:] - WALLS[k, :2]) + rng.normal(0, noise, (n, 2))
    p[: int(n * outliers)] = rng.uniform(0, 12, (int(n * outliers), 2))
    return rng.permutation(p)


def lap_messages(ticks, sonar_mode="ray"):
    """Odom and sonar of ``ticks`` ticks circling the octagon (seed 1), and the world walls."""
    from brooks.services.sim.simulator import SimConfig, Simulator
    from brooks.services.sim.sonar import SonarParams

    data = load_map("octagon")
    sim = Simulator(data, SimConfig(seed=1, sonar=SonarParams(mode=sonar_mode)))
    msgs = []
    for _ in range(ticks):
        tr = sim.truth("r0")
        msgs += [sim.odom("r0"), sim.sonar("r0")]
        dx, dy = tr.x - 6.0, tr.y - 6.0
        tangent = math.atan2(dy, dx) + math.pi / 2 - 0.8 * (2.65 - math.hypot(dx, dy))
        err = (tangent - tr.theta + math.pi) % (2 * math.pi) - math.pi
        w = max(-1.0, min(1.0, 0.4 / 2.65 + 2.0 * err))
        sim.step([Command("r0", tr.tick, tr.t, 0.4, rot_vel=w)])
    return sim.robot_info("r0"), msgs, data.lines


def run_mapper(info, msgs, **options):
    mp = Mapper(info, MapperOptions(**options))
    t = time.perf_counter()
    for m in msgs:
        mp.on_odom(m) if isinstance(m, Odom) else mp.on_sonar(m)
    return mp, time.perf_counter() - t


def bench_pipeline(ticks=3000, sonar_mode="ray", **options):
    """Sim-made odom + sonar through dead reckoning, (grid,) points, batching and lines."""
    info, msgs, _ = lap_messages(ticks, sonar_mode)
    mp, dt = run_mapper(info, msgs, **options)
    n = len(mp.lines.xy)
    print(
        f"pipeline: {n} points from {ticks} ticks ({sonar_mode} sonar, {options}) in {dt:.2f} s: "
        f"{n / dt:,.0f} points/s, {ticks / dt:,.0f} ticks/s"
    )


def bench_grid(res, ticks=440):
    """The grid's cost per sweep (16 beams): update, and judging the sweep's echoes (refine)."""
    info, msgs, _ = lap_messages(ticks, "cone")
    odom = {m.tick: m for m in msgs if isinstance(m, Odom)}
    gp = GridPoints(info.sonar_x, info.sonar_y, info.sonar_heading, info.max_range)
    gp.grid = OccupancyGrid(res=res)
    sweeps = []
    for m in msgs:
        if not isinstance(m, Odom):
            o = odom[m.tick]
            sweeps.append((*gp.beams((o.x, o.y, o.theta)), np.asarray(m.ranges)))
    up, judge = [], []
    for o, h, d in sweeps:
        t = time.perf_counter()
        gp.grid.update(o, h, d, info.max_range)
        up.append(time.perf_counter() - t)
        echo = d < info.max_range
        t = time.perf_counter()
        gp.grid.refine(o[echo], h[echo], d[echo])
        judge.append(time.perf_counter() - t)
    up, judge = np.array(up) * 1000, np.array(judge) * 1000
    print(
        f"grid @ {res} m: update median {np.median(up):.2f} ms, p99 {np.percentile(up, 99):.2f} ms"
        f" per sweep; refine median {np.median(judge):.2f} ms; {gp.grid.shape[1]}x"
        f"{gp.grid.shape[0]} cells"
    )


def bench_lines(n):
    xy = synth(n)
    lm = LineMap()
    t, cpu = time.perf_counter(), time.process_time()
    lm.add(xy, extract=True)
    full, cpu = time.perf_counter() - t, time.process_time() - cpu
    m = map_metrics(xy, lm.segments(), WALLS)
    times = []
    extra = synth(4000, seed=9)
    for i in range(0, len(extra), 5):  # incremental batches of five on top
        t = time.perf_counter()
        lm.add(extra[i : i + 5])
        times.append(time.perf_counter() - t)
    ms = np.array(times) * 1000
    print(
        f"lines @ {n:>6} points: full {full * 1000:.0f} ms (CPU {cpu * 1000:.0f} ms), "
        f"{len(lm.segments())} lines "
        f"(coverage {m['map_line_coverage']:.3f}, false {m['map_line_false_frac']:.3f}); "
        f"incremental batch median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
        f"max {ms.max():.1f} ms"
    )


def octagon_lap(sonar_mode, grid, ticks=440):
    """One lap round the octagon (as the integration test drives), in-process, seed 1."""
    info, msgs, walls = lap_messages(ticks, sonar_mode)
    mp, _ = run_mapper(info, msgs, grid=grid)
    snap = mp.snapshot()
    m = map_metrics(snap.xy, snap.lines, walls)
    print(
        f"octagon lap, {sonar_mode} sonar, {'grid' if grid else 'no grid'}: "
        + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in m.items())
    )


if __name__ == "__main__":
    bench_pipeline(sonar_mode="ray", every=1, grid=False)
    bench_pipeline(sonar_mode="cone", every=1, grid=True)
    bench_pipeline(sonar_mode="cone", grid=True)
    for res in (0.05, 0.1):
        bench_grid(res)
    for n in (10_000, 100_000):
        bench_lines(n)
    for mode in ("ray", "cone"):
        for grid in (False, True):
            octagon_lap(mode, grid)
