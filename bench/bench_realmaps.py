"""Map quality on the real building maps: line coverage, false line share, point error and the
points added while the robot stands still, per map.

    nice -n 10 .venv/bin/python bench/bench_realmaps.py [--ticks 6000] [--seed 1] [--out DIR]
                                                        [--inprocess] [MAP ...]

By default each map (every ``*.map`` in ../shared/maps) is a whole-stack lock-step run of
``brooks run --map MAP --ticks N --seed S`` (default cone sonar, behaviours avoid, follow and
wander): its ``metrics.json`` gives the map figures; the mapper's store (``logs/mapper.map``,
every published batch with its tick) and ``trace.csv`` (true poses) give the points published
at ticks when the robot stood still. ``--inprocess`` runs the same stack in one process instead
(simulator, behaviours, resolver and ``Mapper`` fed every tick's odometry and sonar): faster for
iterating, the same mapper, not always the same path as the distributed stack.

Targets (issue 12): coverage >= 0.6 and false share <= 0.10 on every map, 0 points while still.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks.services.mapper.core import Mapper, MapperOptions  # noqa: E402
from brooks.services.mapper.store import MapStore  # noqa: E402

from brooks.mapmetrics import map_metrics  # noqa: E402

MAPS = ROOT.parent / "shared" / "maps"
STILL_TICKS = 20
"""A tick is 'standing still' when the true pose has moved under ``STILL_M`` and turned under
``STILL_RAD`` over the ``STILL_TICKS`` ticks before it (2 s: longer than the grid's delay of
8 ticks, so no echo heard while moving is confirmed in such a tick)."""
STILL_M = 0.005
STILL_RAD = math.radians(0.5)
COVERAGE, FALSE = 0.6, 0.10


def still_ticks(poses: dict[int, tuple[float, float, float]]) -> set[int]:
    """Ticks at which the robot had stood still for ``STILL_TICKS`` ticks (true poses)."""
    out = set()
    for k, (x, y, th) in poses.items():
        prev = poses.get(k - STILL_TICKS)
        if prev is None:
            continue
        turn = abs((th - prev[2] + math.pi) % (2 * math.pi) - math.pi)
        if math.hypot(x - prev[0], y - prev[1]) < STILL_M and turn < STILL_RAD:
            out.add(k)
    return out


def still_points(batches, poses) -> tuple[int, int]:
    """(points published at still ticks, still ticks) of ``batches`` (MapPoints)."""
    still = still_ticks(poses)
    return sum(len(b.xy) // 2 for b in batches if b.tick in still), len(still)


def whole_stack(path: Path, ticks: int, seed: int, out: Path) -> dict:
    """One ``brooks run`` on the map; its map figures and the points added while still."""
    cmd = [str(ROOT / ".venv" / "bin" / "brooks"), "run", "--map", str(path)]
    cmd += ["--ticks", str(ticks), "--seed", str(seed), "--out", str(out)]
    t = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t
    mfile = out / "metrics.json"
    if not mfile.exists():
        raise SystemExit(f"{path.name}: brooks run wrote no metrics (exit {proc.returncode})")
    m = json.loads(mfile.read_text())
    poses = {}
    for row in (out / "trace.csv").read_text().splitlines()[1:]:
        tick, robot, x, y, th = row.split(",")[:5]  # trace.csv: then odometry, status
        if robot == "r0":
            poses[int(tick)] = (float(x), float(y), float(th))
    store = MapStore(str(out / "logs" / "mapper.map"), "r0")
    batches = store.open().batches
    store.close()
    m["still_points"], m["still_ticks"] = still_points(batches, poses)
    m["wall_s"] = wall
    return m


def drive(path: Path, ticks: int, seed: int):
    """The stack in one process for ``ticks`` ticks: RobotInfo, WorldInfo, every tick's
    (Odom, Sonar) and the true poses by tick. The mapper is passive, so any mapper can be fed
    these afterwards (``replay``)."""
    from brooks.services.arbiter.resolver import resolve
    from brooks.services.sim.simulator import SimConfig, Simulator

    from brooks.behaviour import Observation
    from brooks.launch.inprocess import make_behaviours
    from brooks.mapfile import load_map

    sim = Simulator(load_map(str(path)), SimConfig(seed=seed), epoch=1)
    behaviours = make_behaviours(seed=seed)
    info, world = sim.robot_info("r0"), sim.world_info()
    for b in behaviours:
        b.setup(info)
        b.initialise()
    msgs, poses = [], {}
    for _ in range(ticks + 1):
        odom, sonar = sim.odom("r0"), sim.sonar("r0")
        tr = sim.truth("r0")
        poses[tr.tick] = (tr.x, tr.y, tr.theta)
        msgs.append((odom, sonar))
        obs = Observation.from_messages(info, odom, sonar)
        desires = []
        for b in behaviours:
            wish = b.update(obs)
            if wish is not None:
                desires.append(wish.to_desire("r0", b.name, obs.tick, obs.t, b.priority, b.state))
        sim.step([resolve(desires).command("r0", obs.tick, obs.t)])
    return info, world, msgs, poses


def replay(info, world, msgs, poses, options: MapperOptions | None = None) -> dict:
    """Feed a ``Mapper`` the recorded messages; its map figures and the points while still."""
    mapper = Mapper(info, options or MapperOptions(), world)
    batches = []
    for odom, sonar in msgs:
        out = mapper.on_odom(odom) + mapper.on_sonar(sonar)
        batches += [m for m in out if hasattr(m, "seq")]
    snap = mapper.snapshot()
    m = map_metrics(snap.xy, snap.lines, world.walls)
    m["still_points"], m["still_ticks"] = still_points(batches, poses)
    return m


def in_process(path: Path, ticks: int, seed: int) -> dict:
    """The same stack in one process: the mapper fed every tick's odometry and sonar."""
    t = time.monotonic()
    m = replay(*drive(path, ticks, seed))
    m["wall_s"] = time.monotonic() - t
    return m


def line(name: str, m: dict) -> str:
    """One map's figures on one line."""
    ok = m["map_line_coverage"] >= COVERAGE and m["map_line_false_frac"] <= FALSE
    return (
        f"{name}: coverage {m['map_line_coverage']:.3f}, false {m['map_line_false_frac']:.3f}, "
        f"point error median {m['map_point_err_median_m']:.3f} m p95 "
        f"{m['map_point_err_p95_m']:.3f} m, {m['map_points']} points, {m['map_lines']} lines, "
        f"walls seen {m.get('map_wall_seen_frac', float('nan')):.3f}, coverage of the seen "
        f"{m.get('map_line_coverage_seen', float('nan')):.3f}, "
        f"{m['still_points']} points in {m['still_ticks']} still ticks "
        f"({m['wall_s']:.0f} s){'' if ok and not m['still_points'] else '  MISSES TARGET'}"
    )


def table(rows: list[tuple[str, dict]]) -> str:
    """The maps' figures as a Markdown table (docs/mapper.md, "Real buildings")."""
    out = [
        "| map | coverage | false | walls seen | coverage of the seen | still points | target |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, m in rows:
        ok = m["map_line_coverage"] >= COVERAGE and m["map_line_false_frac"] <= FALSE
        out.append(
            f"| {name} | {m['map_line_coverage']:.3f} | {m['map_line_false_frac']:.3f} | "
            f"{m['map_wall_seen_frac']:.3f} | {m['map_line_coverage_seen']:.3f} | "
            f"{m['still_points']} | {'met' if ok and not m['still_points'] else 'missed'} |"
        )
    return "\n".join(out)


def main(argv: list[str]) -> int:
    """Run every map and print its figures; exit 1 if a map misses a target."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("maps", nargs="*", help=f".map files (default: {MAPS}/*.map)")
    parser.add_argument("--ticks", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", help="keep the runs' output here (default: a temp dir)")
    parser.add_argument("--inprocess", action="store_true", help="one process, no Zenoh")
    args = parser.parse_args(argv)
    paths = [Path(p) for p in args.maps] or sorted(MAPS.glob("*.map"))
    if not paths:
        parser.error(f"no maps: {MAPS} is missing or empty")
    missed, rows = 0, []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.out or tmp)
        for path in paths:
            if args.inprocess:
                m = in_process(path, args.ticks, args.seed)
            else:
                m = whole_stack(path, args.ticks, args.seed, base / path.stem)
            print(line(path.name, m), flush=True)
            rows.append((path.stem, m))
            bad = m["map_line_coverage"] < COVERAGE or m["map_line_false_frac"] > FALSE
            missed += bad or m["still_points"] > 0
    print(table(rows))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
