"""Simulator speed against issue 14's targets, with ir-sim's figure on the same world beside it.

``Simulator`` alone, no Zenoh, full cone sonar. Each robot wanders with a trivial reactive rule
read from its own sonar (cruise at 0.3 m/s on a slow arc; turn on the spot when the front
transducers see something within 0.6 m), so free motion, near-wall pymunk stepping, contacts,
sonar and odometry all take their share. ``step`` is ``Simulator.step`` (physics, odometry,
sonar of every robot, clearance); ``+msgs`` adds building every robot's Odom, Sonar and Truth
messages as the service does each tick. ``cpu`` divides by this process's CPU time, steadier on a
busy machine. x real = ticks/s times dt (0.1 s).

Worlds: ``arena`` (8 walls); ``square`` (12 x 12 m); ``hall``: a 100 x 100 m box with 400 pillars
and 1,000 robots spread 3 m apart; the largest real map of ../shared/maps (by walls + points);
``scan60k``: that map's walls resampled as 60,000 DATA points (1 cm noise), as a laser-scanned
map; and any ``--map PATH``. ir-sim (optional: ``pip install -e '.[bench]'``) gets the same walls as
linestrings, circle robots of the same radius and a 16-beam 5 m lidar, stepped with the same
speeds; it has no cheap point obstacle, so maps with DATA points show no ir-sim figure.

Run: ``.venv/bin/python bench/bench_sim.py`` (about 2 minutes; ``--budget S`` per figure).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks.services.sim.simulator import SimConfig, Simulator  # noqa: E402
from brooks.services.sim.sonar import SonarParams  # noqa: E402

from brooks.mapfile import MapData, MapObject, load_map  # noqa: E402
from brooks.messages import Command  # noqa: E402

MAPS = ROOT.parent / "shared" / "maps"
ARENA_TARGET = 20_000.0
"""ticks/s: issue 14's one-robot target."""
FLEET_TARGET = 10.0
"""ticks/s: 1,000 robots at least at real time."""
WITHIN = 3.0
"""A big map's rate must be within this factor of the arena's."""


def hall() -> tuple[MapData, list[tuple[float, float, float]]]:
    """A 100 x 100 m box with 400 pillars (0.4 m squares) and 1,056 poses 3 m apart."""
    lines = [(0, 0, 100, 0), (100, 0, 100, 100), (100, 100, 0, 100), (0, 100, 0, 0)]
    for i in range(20):
        for j in range(20):
            x, y = 3.5 + 5.0 * i, 3.5 + 5.0 * j
            lines += [(x, y, x + 0.4, y), (x + 0.4, y, x + 0.4, y + 0.4)]
            lines += [(x + 0.4, y + 0.4, x, y + 0.4), (x, y + 0.4, x, y)]
    poses = [(2.0 + 3.0 * (k % 32), 2.0 + 3.0 * (k // 32), 0.3 * k) for k in range(1056)]
    home = MapObject("RobotHome", 2.0, 2.0, 0.0)
    return MapData("hall", lines=lines, objects=[home]), poses


def largest_real_map() -> Path | None:
    """The map of ../shared/maps with the most walls + points, or None without the folder."""
    maps = sorted(MAPS.glob("*.map"))
    if not maps:
        return None
    return max(maps, key=lambda p: (len((d := load_map(str(p))).lines) + len(d.points), p.name))


def scan_map(data: MapData, count: int = 60_000, seed: int = 1) -> MapData:
    """``data``'s walls resampled as ``count`` DATA points along them, 1 cm Gaussian noise."""
    seg = np.array(data.lines, dtype=float).reshape(-1, 4)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    rng = np.random.default_rng(seed)
    which = rng.choice(len(seg), count, p=length / length.sum())
    u = rng.uniform(0, 1, count)[:, None]
    pts = seg[which, :2] + u * (seg[which, 2:] - seg[which, :2]) + rng.normal(0, 0.01, (count, 2))
    name = f"{data.name}-scan{count // 1000}k"
    pts = [(float(x), float(y)) for x, y in pts]
    return MapData(name, lines=list(data.lines), points=pts, objects=list(data.objects))


def spread(sim: Simulator, poses) -> Simulator:
    """Move r1.. to the free ones of ``poses`` (3 m apart: they cannot overlap each other), at
    rest, then sense once (``teleport`` would sense the whole fleet after every robot)."""
    if not poses:
        return sim
    free = [p for p in poses[1:] if sim.world.distance(np.array([p[:2]]))[0] > 0.5]
    for name, p in zip(sim.names[1:], free, strict=False):
        r = sim.robots[name]
        r.place(*p)
        sim.space.reindex_shapes_for_body(r.body)
    sim._sense()
    return sim


def measure(data, robots, budget, messages=False, poses=None) -> tuple[float, float]:
    """(ticks per wall second, ticks per CPU second) of ``Simulator.step`` with the wander rule."""
    sim = spread(Simulator(data, SimConfig(robots=robots, seed=1, sonar=SonarParams())), poses)
    sim.step([])
    sim.clearance()  # the first call builds the world's grids: not part of a tick
    cruise = [Command(robot=r, tick=0, t=0.0, v=0.3, rot_vel=0.15) for r in sim.names]
    turn = [Command(robot=r, tick=0, t=0.0, v=0.0, rot_vel=0.8) for r in sim.names]
    ticks, start, cpu = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < budget or ticks < 2:
        blocked = sim.ranges()[:, 2:6].min(axis=1) < 0.6
        cmds = [t if b else c for c, t, b in zip(cruise, turn, blocked, strict=True)]
        for c in cmds:
            c.tick, c.epoch = sim.tick, sim.epoch
        sim.step(cmds)
        if messages:
            for r in sim.names:
                sim.odom(r), sim.sonar(r), sim.truth(r)
        ticks += 1
    return ticks / (time.perf_counter() - start), ticks / (time.process_time() - cpu)


def irsim_rate(data: MapData, robots: int, budget: float, poses=None) -> float | None:
    """ir-sim's ticks/s on the same walls and robots (16-beam 5 m lidar), None without ir-sim
    or when the map has DATA points."""
    try:
        import irsim
        import yaml
    except ImportError:
        return None
    if data.points:
        return None
    sim = spread(Simulator(data, SimConfig(robots=robots, seed=1)), poses)  # the same poses
    states = [list(sim.robots[n].pose) for n in sim.names]
    (x0, y0), (x1, y1) = data.bounds()
    world = {
        "world": {"height": float(y1 - y0 + 2), "width": float(x1 - x0 + 2), "step_time": 0.1,
                  "sample_time": 0.1, "offset": [float(x0 - 1), float(y0 - 1)]},
        "robot": [{"number": robots, "distribution": {"name": "manual"},
                   "kinematics": {"name": "diff"}, "shape": {"name": "circle", "radius": 0.34},
                   "state": [[float(v) for v in s] for s in states],
                   "sensors": [{"name": "lidar2d", "range_min": 0, "range_max": 5.0,
                                "angle_range": 2 * math.pi, "number": 16, "noise": False}]}],
        "obstacle": [{"number": 1, "state": [0, 0, 0], "shape": {"name": "linestring",
                      "vertices": [[float(a), float(b)], [float(c), float(d)]]}}
                     for a, b, c, d in data.lines],
    }  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "world.yaml"
        path.write_text(yaml.safe_dump(world))
        env = irsim.make(str(path), display=False, log_level="ERROR")
    action = [np.array([[0.3], [0.15]])] * robots
    env.step(action=action)
    ticks, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < budget or ticks < 1:
        env.step(action=action)
        ticks += 1
    return ticks / (time.perf_counter() - t0)


def main(argv=None) -> None:
    """Measure every figure and print it beside its target and ir-sim's."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=3.0, help="s of wall time per figure")
    ap.add_argument("--map", action="append", default=[], help="extra .map to measure")
    ap.add_argument("--no-irsim", action="store_true", help="skip ir-sim")
    ap.add_argument("--no-fleet", action="store_true", help="skip the 1,000-robot hall")
    ap.add_argument("--irsim-fleet", action="store_true", help="ir-sim on the hall too (slow)")
    args = ap.parse_args(argv)
    arena = load_map("arena")
    rows = [("arena", arena, 1, None), ("square", load_map("square"), 10, None),
            ("square", load_map("square"), 100, None)]  # fmt: skip
    if not args.no_fleet:
        data, poses = hall()
        rows.append(("hall", data, 1000, poses))
    real = largest_real_map()
    if real is None:
        print(f"no maps in {MAPS}: the real-map rows are left out")
    else:
        rows.append((real.name, load_map(str(real)), 1, None))
        rows.append(("scan60k", scan_map(load_map(str(real))), 1, None))
    for p in args.map:
        rows.append((Path(p).name, load_map(p), 1, None))
    print(f"budget {args.budget} s per figure; ticks/s by wall clock, cpu: per CPU second")
    print(f"{'world':>18} {'robots':>6} {'walls':>5} {'points':>6} {'step':>7} {'(cpu)':>7} "
          f"{'x real':>7} {'+msgs':>7} {'ir-sim':>7}  target")  # fmt: skip
    arena_cpu = None
    for name, data, robots, poses in rows:
        budget = args.budget if robots < 1000 else max(args.budget, 5.0)
        wall, cpu = measure(data, robots, budget, False, poses)
        msgs, _ = measure(data, robots, budget, True, poses)
        skip = args.no_irsim or (robots >= 1000 and not args.irsim_fleet)
        irs = None if skip else irsim_rate(data, robots, min(budget, 3.0), poses)
        if name == "arena":
            arena_cpu = cpu
            target = f">= {ARENA_TARGET:,.0f}: {cpu / ARENA_TARGET:.2f} of it (cpu)"
        elif robots == 1000:
            target = f">= {FLEET_TARGET:.0f}: {cpu / FLEET_TARGET:.2f}x (cpu)"
        elif robots == 1 and arena_cpu:
            slower = arena_cpu / cpu
            ok = "met" if slower <= WITHIN else "not met"
            target = f"arena/this {slower:.2f} (cpu), within {WITHIN:.0f}x: {ok}"
        else:
            target = ""
        irs_s = "-" if irs is None else f"{irs:7.1f}"
        size = f"{len(data.lines):>5} {len(data.points):>6}"
        figs = f"{wall:>7.0f} {cpu:>7.0f} {cpu * 0.1:>7.1f} {msgs:>7.0f} {irs_s:>7}"
        print(f"{name:>18} {robots:>6} {size} {figs}  {target}", flush=True)


if __name__ == "__main__":
    main()
