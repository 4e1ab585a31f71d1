"""The mapper for many robots in one process: ``brooks fleet mapper [mapper flags]
(--unit JSON ... | --units FILE)``; a unit may name its robot's ``store`` (``--store``).

Fleet mode (``brooks.fleet``): one subscription each to ``<ns>/*/odom`` and ``<ns>/*/sonar``
into one queue, drained on the main thread; each message goes to its robot's own ``Mapper``
and ``MapperNode`` (core.py, service.py), which publish that robot's pose, points and lines and
serve its snapshot, exactly as a one-robot mapper. A unit holds ``<ns>/alive/mapper.<robot>``
(declared once its store is reloaded); dropping it closes the store and undeclares the token.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from dataclasses import replace

from brooks.services.mapper.core import Mapper, MapperOptions
from brooks.services.mapper.service import (
    MapperNode,
    add_mapper_flags,
    mapper_options,
    open_store,
)

from brooks import bus, fleet, node
from brooks.messages import Odom, RobotInfo, Sonar, WorldInfo

log = logging.getLogger("brooks.mapper")


class MapperFleet:
    """The units of the mapper: robot -> (MapperNode, its token)."""

    def __init__(self, session, keys, options: MapperOptions, world: WorldInfo, stop):
        self.session, self.keys, self.options, self.world = session, keys, options, world
        self.stop = stop
        self.dispatch = fleet.Dispatch(keys.ns)
        self.inbox = bus.Inbox((Odom, Sonar), name="mapper.fleet")

    def subscribe(self) -> list:
        """The two wildcard subscriptions every unit shares."""
        return [
            self.session.declare_subscriber(self.keys.odom("*"), self.inbox),
            self.session.declare_subscriber(self.keys.sonar("*"), self.inbox),
        ]

    def add(self, unit: dict):
        """Start mapping ``unit["robot"]`` (its store reloaded first); None if stopping."""
        robot, k = unit["robot"], self.keys
        info = bus.fetch_until(self.session, k.robot_info(robot), RobotInfo, self.stop)
        if info is None:
            return None
        key_of = {Odom: k.odom(robot), Sonar: k.sonar(robot)}
        opts = replace(self.options, robot=robot)
        reject = self.inbox.reject
        mapper = Mapper(info, opts, self.world, reject=lambda m, why: reject(key_of[type(m)], why))
        store = open_store(unit["store"], mapper) if unit.get("store") else None
        mnode = MapperNode(self.session, k, mapper, store)
        self.dispatch.add(robot, lambda _key, msg: mnode.take(msg))
        held = contextlib.ExitStack()
        held.enter_context(node.tokens(self.session, k.alive(f"mapper.{robot}")))
        log.info("mapper live for %s (%s, %d transducers)", robot, info.model, len(info.sonar_x))
        return mnode, held

    def drop(self, robot: str, handle) -> None:
        """Stop mapping ``robot``: its token, its store and its publishers go."""
        mnode, held = handle
        held.close()
        self.dispatch.remove(robot)
        log.info("mapper %s stopping: %s", robot, mnode.summary(self.inbox.rejected))
        mnode.close()
        for pub in mnode.pubs.values():
            pub.undeclare()

    def drain(self) -> None:
        """Map what has arrived (waits up to 0.1 s for the first message)."""
        item = self.inbox.get(timeout=0.1)
        while item is not None:
            self.dispatch(*item)
            item = self.inbox.get(timeout=0) if not self.stop.is_set() else None


def main(
    bus_cfg: bus.BusConfig,
    options: MapperOptions,
    units: dict[str, dict],
    units_file: str | None,
    stop: threading.Event | None = None,
) -> int:
    """Map the units' robots until ``stop`` is set."""
    stop = stop or threading.Event()
    keys = bus_cfg.keys
    with bus.open_session(bus_cfg) as session:
        world = bus.fetch_until(session, keys.world(), WorldInfo, stop)
        if world is None:
            return 0
        host = MapperFleet(session, keys, options, world, stop)
        subs = host.subscribe()
        log.info("mapper fleet up")
        reconciler = fleet.Reconciler(host.add, host.drop)
        fleet.serve(stop, fleet.UnitSource(units, units_file), reconciler, 0.0, host.drain)
        for sub in subs:
            sub.undeclare()
    return 0


def cli(argv: list[str]) -> int:
    """``brooks fleet mapper ...``; bad flags exit 2."""
    parser = node.parser("brooks fleet mapper", "the mapper for many robots", "mapper")
    add_mapper_flags(parser)
    fleet.add_unit_args(parser)
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    units = fleet.units_from_args(args, parser)
    return node.run(args, main, bus_cfg, mapper_options(args, "r0"), units, args.units)
