"""The arbiter for many robots in one process: ``brooks fleet arbiter [--deadline S]
[--require NAME,...] (--unit JSON ... | --units FILE)``.

Fleet mode (``brooks.fleet``): one subscription each to ``<ns>/*/sonar`` and
``<ns>/*/desire/*``; each message goes to its robot's own ``ArbiterNode`` and ``Arbiter``
(service.py, book.py), which track that robot's live behaviours
(``<ns>/<robot>/alive/behaviour/*``), so every robot is arbitrated exactly as by a one-robot
arbiter. A unit holds ``<ns>/alive/arbiter.<robot>`` and
``<ns>/<robot>/alive/controller/arbiter``; dropping it undeclares them, so the lock-step
simulator stops waiting for that robot and its watchdog stops it, as when a one-robot arbiter
dies.
"""

from __future__ import annotations

import contextlib
import logging
import threading

from brooks.services.arbiter.book import Arbiter
from brooks.services.arbiter.service import (
    ArbiterNode,
    add_arbiter_flags,
    default_deadline,
    require_from_args,
)

from brooks import bus, fleet, node
from brooks.messages import Desire, Sonar, WorldInfo

log = logging.getLogger("brooks.arbiter")


class ArbiterFleet:
    """The units of the arbiter: robot -> (ArbiterNode, its Liveliness, publishers, tokens)."""

    def __init__(self, session, keys, deadline: float, require: tuple[str, ...]):
        self.session, self.keys = session, keys
        self.deadline, self.require = deadline, require
        self.dispatch = fleet.Dispatch(keys.ns)
        self.inbox = bus.Inbox((Sonar, Desire), name="arbiter.fleet", on_message=self.dispatch)
        self.nodes: dict[str, ArbiterNode] = {}  # copy on write, read by ``tick``

    def subscribe(self) -> list:
        """The two wildcard subscriptions every unit shares."""
        return [
            self.session.declare_subscriber(self.keys.sonar("*"), self.inbox),
            self.session.declare_subscriber(self.keys.desires("*"), self.inbox),
        ]

    def add(self, unit: dict):
        """Start arbitrating for ``unit["robot"]``."""
        robot, k = unit["robot"], self.keys
        live = bus.Liveliness(self.session, k.alive_behaviours(robot))
        anode = ArbiterNode(live, reject=self.inbox.reject)
        pubs = (
            bus.publisher(self.session, k.cmd(robot)),
            bus.publisher(self.session, k.arbiter_status(robot)),
        )
        anode.start(Arbiter(robot, self.deadline, self.require), *pubs)
        self.dispatch.add(robot, anode)
        self.nodes = {**self.nodes, robot: anode}
        held = contextlib.ExitStack()
        alive = (k.alive(f"arbiter.{robot}"), k.alive_controller(robot, "arbiter"))
        held.enter_context(node.tokens(self.session, *alive))
        return anode, live, pubs, held

    def drop(self, robot: str, handle) -> None:
        """Stop arbitrating for ``robot``: tokens first, then the node."""
        anode, live, pubs, held = handle
        held.close()
        self.dispatch.remove(robot)
        self.nodes = {r: n for r, n in self.nodes.items() if r != robot}
        anode.close()
        live.undeclare()
        for pub in pubs:
            pub.undeclare()

    def tick(self) -> None:
        """Every unit's deadlines and liveliness changes (the one-robot main loop's ``tick``)."""
        for anode in self.nodes.values():
            anode.tick()


def main(
    bus_cfg: bus.BusConfig,
    deadline: float | None,
    require: tuple[str, ...],
    units: dict[str, dict],
    units_file: str | None,
    stop: threading.Event | None = None,
) -> int:
    """Arbitrate for the units until ``stop`` is set."""
    stop = stop or threading.Event()
    keys = bus_cfg.keys
    with bus.open_session(bus_cfg) as session:
        world = bus.fetch_until(session, keys.world(), WorldInfo, stop)
        if world is None:
            return 0
        deadline = deadline if deadline is not None else default_deadline(world)
        host = ArbiterFleet(session, keys, deadline, require)
        subs = host.subscribe()
        log.info(
            "arbiter fleet up (%s, dt %.3f s, deadline %.3f s, required: %s)",
            world.mode,
            world.dt,
            deadline,
            ", ".join(require) or "none",
        )
        reconciler = fleet.Reconciler(host.add, host.drop)
        fleet.serve(stop, fleet.UnitSource(units, units_file), reconciler, 0.01, host.tick)
        for sub in subs:
            sub.undeclare()
    return 0


def cli(argv: list[str]) -> int:
    """``brooks fleet arbiter ...``; bad flags exit 2."""
    parser = node.parser("brooks fleet arbiter", "the arbiter for many robots", "arbiter")
    add_arbiter_flags(parser)
    fleet.add_unit_args(parser)
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    require = require_from_args(args, parser)
    units = fleet.units_from_args(args, parser)
    return node.run(args, main, bus_cfg, args.deadline, require, units, args.units)
