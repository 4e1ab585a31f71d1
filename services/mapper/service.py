"""The mapper service: ``brooks mapper [--robot r0] [--batch 5] [--every 2] [--max-range 5.0]
[--line-every 10] [--no-grid] [--grid-res 0.05] [--grid-cone 30] [--store PATH]``.

Passive: it listens to ``odom`` and ``sonar``, publishes the dead-reckoned ``map/pose`` every tick,
``map/points`` per batch and ``map/lines`` when they change (at most every ``--line-every``
ticks), and serves ``map/snapshot``. It holds ``<ns>/alive/mapper.<robot>`` but no controller
token, so the simulator never waits for it. With ``--store`` every batch is appended to a file
(store.py) before it is published, and the file is read back at start, so a
restarted mapper serves the map it had. The token is declared once that reload is done.
"""

from __future__ import annotations

import logging
import math
import threading

from brooks.services.mapper.core import GRID_CONE_DEG, Mapper, MapperOptions
from brooks.services.mapper.store import MapStore

from brooks import bus, node
from brooks.keys import check_chunk
from brooks.messages import MapLines, MapPoints, Odom, Pose, Sonar, WorldInfo

log = logging.getLogger("brooks.mapper")


class MapperNode:
    """The mapper's Zenoh adapter: feeds each Odom or Sonar to the ``Mapper`` (the pure core),
    stores every point batch (with a store) before it publishes it, and serves the snapshot."""

    FAILURES_SHOWN = 10
    """Update failures logged in full; after that only every hundredth."""

    def __init__(self, session, keys, mapper: Mapper, store: MapStore | None = None):
        robot = mapper.opt.robot
        self.mapper, self.store = mapper, store
        self.failures = 0  # messages whose update raised
        self.pubs = {
            Pose: bus.publisher(session, keys.map_pose(robot)),
            MapPoints: bus.publisher(session, keys.map_points(robot)),
            MapLines: bus.publisher(session, keys.map_lines(robot)),
        }
        self.queryable = bus.serve(
            session,
            keys.map_snapshot(robot),
            lambda _req: mapper.snapshot(),
            name=f"mapper.{robot}.snapshot",
        )

    def take(self, msg: Odom | Sonar) -> None:
        """Map one message and publish what it produced; a mapping bug costs that message."""
        mapper = self.mapper
        try:
            out = mapper.on_odom(msg) if isinstance(msg, Odom) else mapper.on_sonar(msg)
            lines = mapper.lines_due()
            if lines is not None:
                out.append(lines)
        except Exception:
            self.failures += 1
            if self.failures <= self.FAILURES_SHOWN or self.failures % 100 == 0:
                log.exception("mapper: update failed (#%d)", self.failures)
            return
        for m in out:
            if self.store is not None and isinstance(m, MapPoints):
                self.store.append(m)  # on disk before anyone has seen it
            bus.put(self.pubs[type(m)], m)

    def summary(self, rejected: int) -> str:
        """One line of what this mapper did (logged at stop); ``rejected``: the inbox's count."""
        mp, grid, store = self.mapper, self.mapper.gridpts, self.store
        grid_text = (
            "no grid"
            if grid is None
            else f"grid {grid.grid.shape[1]}x{grid.grid.shape[0]} cells, "
            f"{grid.accepted} echoes confirmed, {grid.rejected} rejected"
        )
        refused = ", ".join(f"{k} {v}" for k, v in sorted(mp.refused.items())) or "-"
        return (
            f"{len(mp.lines.xy)} points ({mp.reloaded} reloaded), {len(mp.lines.lines)} lines, "
            f"{mp.seq} batches, {mp.unpaired} unpaired sweeps, {mp.still} sweeps skipped standing "
            f"still, {rejected} rejected messages "
            f"({refused}), {mp.outside} points outside the world, {mp.gate.epochs} runs, "
            f"{mp.resyncs} encoder re-anchorings, {grid_text}"
            + ("" if store is None else f", {store.written} batches stored")
        )

    def close(self) -> None:
        """Close the store and stop serving the snapshot."""
        if self.store is not None:
            self.store.close()
        self.queryable.undeclare()


def open_store(path: str, mapper: Mapper) -> MapStore:
    """Open the durable map at ``path`` and put what it holds back into ``mapper``."""
    store = MapStore(path, mapper.opt.robot)
    found = store.open()
    kept = mapper.preload(found.batches)
    log.info(
        "map store %s: reloaded %d batches, %d points (%d outside the world dropped)%s",
        path,
        len(found.batches),
        kept,
        mapper.outside,
        f"; set aside: {found.bad}" if found.bad else "",
    )
    return store


def main(
    bus_cfg: bus.BusConfig,
    options: MapperOptions,
    stop: threading.Event | None = None,
    store_path: str | None = None,
) -> int:
    """Map one robot until ``stop`` is set; with ``store_path``, durably (module doc)."""
    stop = stop or threading.Event()
    robot, keys = options.robot, bus_cfg.keys
    inbox = bus.Inbox((Odom, Sonar), name=f"mapper.{robot}")
    key_of = {Odom: keys.odom(robot), Sonar: keys.sonar(robot)}
    with bus.open_session(bus_cfg) as session:
        subs, info = bus.join_robot(session, keys, robot, inbox, stop)
        world = bus.fetch_until(session, keys.world(), WorldInfo, stop) if info else None
        if world is None:
            return 0
        mapper = Mapper(
            info, options, world, reject=lambda msg, why: inbox.reject(key_of[type(msg)], why)
        )
        store = None if store_path is None else open_store(store_path, mapper)
        mnode = MapperNode(session, keys, mapper, store)
        with node.tokens(session, keys.alive(f"mapper.{robot}")):
            log.info(
                "mapper live for %s (%s, %d transducers)", robot, info.model, len(info.sonar_x)
            )
            while not stop.is_set():
                item = inbox.get(timeout=0.1)
                if item is not None:
                    mnode.take(item[1])
            log.info("mapper stopping: %s", mnode.summary(inbox.rejected))
            mnode.close()
        for sub in subs:
            sub.undeclare()
    return 0


POSITIVE_FLAGS = (
    ("batch", int, "points per batch"),
    ("every", int, "use every n-th sonar sweep"),
    ("max_range", float, "m; echoes at or beyond it are not points"),
    ("line_every", int, "ticks between line publications"),
    ("grid_res", float, "m, grid cell size"),
)
"""The mapper's flags that take a number above 0: ``MapperOptions`` field, type, help (the
default is the field's)."""


def add_mapper_flags(parser) -> None:
    """The mapping flags (all but ``--robot`` and ``--store``): the one-robot mapper's and
    the fleet's."""
    for field, kind, text in POSITIVE_FLAGS:
        default = getattr(MapperOptions, field)
        parser.add_argument(
            "--" + field.replace("_", "-"),
            type=node.positive(kind),
            default=default,
            help=f"{text} (default {default})",
        )
    parser.add_argument(
        "--midpoint",
        action="store_true",
        help="midpoint-heading dead reckoning (default: the report's formula)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=MapperOptions.seed,
        help=f"random seed of RANSAC (default {MapperOptions.seed})",
    )
    parser.add_argument(
        "--no-grid",
        action="store_true",
        help="publish every echo on its transducer's axis (the report's points; right for a "
        "single-ray sonar) instead of the occupancy grid's confirmed points",
    )
    parser.add_argument(
        "--grid-cone",
        type=node.number(float, 0.0, 180.0, open_low=True, open_high=True),
        default=GRID_CONE_DEG,
        help=f"degrees, beam width of the grid's sonar model (default {GRID_CONE_DEG:g})",
    )


def mapper_options(args, robot: str) -> MapperOptions:
    """``MapperOptions`` for ``robot`` from the flags of ``add_mapper_flags``."""
    return MapperOptions(
        robot=robot,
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


def cli(argv: list[str]) -> int:
    """``brooks mapper ...``; bad flags exit 2."""
    parser = node.parser("brooks mapper", __doc__.split("\n\n")[1], "mapper")
    parser.add_argument("--robot", default=MapperOptions.robot)
    add_mapper_flags(parser)
    parser.add_argument(
        "--store",
        metavar="PATH",
        help="append every point batch to this file and reload it at start (a restart keeps "
        "the map; delete the file for a new map)",
    )
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    try:
        check_chunk(args.robot, "robot")
    except ValueError as exc:
        parser.error(str(exc))
    options = mapper_options(args, args.robot)
    return node.run(args, main, bus_cfg, options, store_path=args.store)
