"""The mapper service: ``brooks mapper [--robot r0] [--batch 5] [--every 2] [--max-range 5.0]
[--line-every 10] [--no-grid] [--grid-res 0.05] [--grid-cone 30] [--store PATH]``.

Passive: it listens to ``odom`` and ``sonar``, publishes the dead-reckoned ``map/pose`` every tick,
``map/points`` per batch and ``map/lines`` when they change (at most every ``--line-every``
ticks), and serves ``map/snapshot``. It holds ``<ns>/alive/mapper.<robot>`` but no controller
token, so the simulator never waits for it. With ``--store`` every batch is appended to a file
(services/mapper/store.py) before it is published, and the file is read back at start, so a
restarted mapper serves the map it had. The token is declared once that reload is done.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import threading

from brooks.services.mapper.core import Mapper, MapperOptions
from brooks.services.mapper.store import MapStore

from brooks import bus as zbus
from brooks.keys import check_chunk
from brooks.logs import setup_logging
from brooks.messages import MapLines, MapPoints, Odom, Pose, Sonar, WorldInfo

log = logging.getLogger("brooks.mapper")


def main(
    bus: zbus.BusConfig,
    options: MapperOptions,
    stop: threading.Event | None = None,
    store_path: str | None = None,
) -> int:
    """Map one robot until ``stop`` is set; with ``store_path``, durably (module doc)."""
    stop = stop or threading.Event()
    robot, keys = options.robot, bus.keys
    inbox = zbus.Inbox((Odom, Sonar), name=f"mapper.{robot}")
    key_of = {Odom: keys.odom(robot), Sonar: keys.sonar(robot)}
    with zbus.open_session(bus) as session:
        subs, info = zbus.join_robot(session, keys, robot, inbox, stop)
        world = zbus.fetch_until(session, keys.world(), WorldInfo, stop) if info else None
        if world is None:
            return 0
        mapper = Mapper(
            info, options, world, reject=lambda msg, why: inbox.reject(key_of[type(msg)], why)
        )
        store = None
        if store_path is not None:
            store = MapStore(store_path, robot)
            found = store.open()
            kept = mapper.preload(found.batches)
            log.info(
                "map store %s: reloaded %d batches, %d points (%d outside the world dropped)%s",
                store_path,
                len(found.batches),
                kept,
                mapper.outside,
                f"; set aside: {found.bad}" if found.bad else "",
            )
        pubs = {
            Pose: zbus.publisher(session, keys.map_pose(robot)),
            MapPoints: zbus.publisher(session, keys.map_points(robot)),
            MapLines: zbus.publisher(session, keys.map_lines(robot)),
        }
        queryable = zbus.serve(
            session,
            keys.map_snapshot(robot),
            lambda _req: mapper.snapshot(),
            name=f"mapper.{robot}.snapshot",
        )
        token = session.liveliness().declare_token(keys.alive(f"mapper.{robot}"))
        log.info("mapper live for %s (%s, %d transducers)", robot, info.model, len(info.sonar_x))
        failures = 0
        while not stop.is_set():
            item = inbox.get(timeout=0.1)
            if item is None:
                continue
            msg = item[1]
            try:
                out = mapper.on_odom(msg) if isinstance(msg, Odom) else mapper.on_sonar(msg)
                lines = mapper.lines_due()
                if lines is not None:
                    out.append(lines)
            except Exception:  # a mapping bug costs one message, not the service
                failures += 1
                if failures <= 10 or failures % 100 == 0:
                    log.exception("mapper: update failed (#%d)", failures)
                continue
            for m in out:
                if store is not None and isinstance(m, MapPoints):
                    store.append(m)  # on disk before anyone has seen it
                zbus.put(pubs[type(m)], m)
        grid = mapper.gridpts
        log.info(
            "mapper stopping: %d points (%d reloaded), %d lines, %d batches, %d unpaired sweeps, "
            "%d rejected messages (%s), %d points outside the world, %d runs, %d encoder "
            "re-anchorings, %s%s",
            len(mapper.lines.xy),
            mapper.reloaded,
            len(mapper.lines.lines),
            mapper.seq,
            mapper.unpaired,
            inbox.rejected,
            ", ".join(f"{k} {v}" for k, v in sorted(mapper.refused.items())) or "-",
            mapper.outside,
            mapper.gate.epochs,
            mapper.resyncs,
            "no grid"
            if grid is None
            else f"grid {grid.grid.shape[1]}x{grid.grid.shape[0]} cells, "
            f"{grid.accepted} echoes confirmed, {grid.rejected} rejected",
            "" if store is None else f", {store.written} batches stored",
        )
        if store is not None:
            store.close()
        token.undeclare()
        queryable.undeclare()
        for sub in subs:
            sub.undeclare()
    return 0


def positive(kind):
    def parse(text: str):
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"{text}: must be positive")
        return value

    return parse


def cli(argv: list[str]) -> int:
    """``brooks mapper ...``; bad flags exit 2."""
    parser = argparse.ArgumentParser(prog="brooks mapper", description=__doc__.split("\n\n")[1])
    parser.add_argument("--robot", default="r0")
    parser.add_argument("--batch", type=positive(int), default=5, help="points per batch")
    parser.add_argument(
        "--every", type=positive(int), default=2, help="use every n-th sonar sweep (default 2)"
    )
    parser.add_argument(
        "--max-range",
        type=positive(float),
        default=5.0,
        help="m; echoes at or beyond it are not points (default 5.0)",
    )
    parser.add_argument(
        "--line-every",
        type=positive(int),
        default=10,
        help="ticks between line publications (default 10)",
    )
    parser.add_argument(
        "--midpoint",
        action="store_true",
        help="midpoint-heading dead reckoning (default: the seed's formula)",
    )
    parser.add_argument("--seed", type=int, default=0, help="RANSAC seed")
    parser.add_argument(
        "--no-grid",
        action="store_true",
        help="publish every echo on its transducer's axis (the seed's points; right for a "
        "single-ray sonar) instead of the occupancy grid's confirmed points",
    )
    parser.add_argument(
        "--grid-res", type=positive(float), default=0.05, help="m, grid cell size (default 0.05)"
    )
    parser.add_argument(
        "--grid-cone",
        type=positive(float),
        default=30.0,
        help="degrees, beam width of the grid's sonar model (default 30)",
    )
    parser.add_argument(
        "--store",
        metavar="PATH",
        help="append every point batch to this file and reload it at start (a restart keeps "
        "the map; delete the file for a new map)",
    )
    parser.add_argument("--log-level", default="INFO")
    zbus.add_bus_args(parser)
    args = parser.parse_args(argv)
    bus = zbus.bus_from_args(args, parser)
    if args.grid_cone >= 180.0:
        parser.error("--grid-cone: must be below 180 degrees")
    try:
        check_chunk(args.robot, "robot")
    except ValueError as exc:
        parser.error(str(exc))
    options = MapperOptions(
        robot=args.robot,
        batch=args.batch,
        every=args.every,
        max_range=args.max_range,
        line_every=args.line_every,
        midpoint=args.midpoint,
        seed=args.seed,
        grid=not args.no_grid,
        grid_res=args.grid_res,
        grid_cone=math.radians(args.grid_cone),
    )
    setup_logging(args.log_level)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    return main(bus, options, stop, args.store)
