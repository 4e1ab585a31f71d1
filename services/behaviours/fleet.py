"""One behaviour for many robots in one process: ``brooks fleet behaviour IMPL [--name NAME]
[--priority P] [--param KEY=VALUE ...] (--unit JSON ... | --units FILE)``.

Fleet mode (``brooks.fleet``): the process subscribes once to ``<ns>/*/odom``, ``<ns>/*/sonar``
and ``<ns>/*/arbiter/status`` and passes each message to the robot's own ``BehaviourNode``
(runner.py): one behaviour instance per robot, seeded by its unit's ``seed`` exactly as the
one-robot runner's ``--seed`` (``brooks.behaviour.behaviour_seed(run, robot_index, slot)``
from the service table), so a robot's desires are the same in either layout. Each unit fetches
its robot's ``RobotInfo``, then declares ``<ns>/alive/<NAME>.<robot>`` and
``<ns>/<robot>/alive/behaviour/<NAME>``; dropping the unit (the units file says so, or the
process stops) undeclares them, so the arbiter sees the behaviour gone for that robot only.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from dataclasses import replace

from brooks.services.behaviours.runner import (
    BehaviourNode,
    RunnerOptions,
    behaviour_of,
    impl_params,
)

from brooks import bus, fleet, node
from brooks.behaviour import registered
from brooks.keys import check_chunk
from brooks.messages import ArbiterStatus, Odom, RobotInfo, Sonar

log = logging.getLogger("brooks.behaviour")


class BehaviourFleet:
    """The units of one behaviour: robot -> (BehaviourNode, its publisher, its tokens)."""

    def __init__(self, session, keys, options: RunnerOptions, stop: threading.Event):
        self.session, self.keys, self.options, self.stop = session, keys, options, stop
        self.dispatch = fleet.Dispatch(keys.ns)
        self.sensors = bus.Inbox((Odom, Sonar), name=f"{self.name}.fleet", on_message=self.dispatch)
        self.verdicts = bus.Inbox(
            ArbiterStatus, name=f"{self.name}.fleet", on_message=self.dispatch
        )

    @property
    def name(self) -> str:
        """The behaviour's service name (its desire key's last chunk)."""
        return self.options.name or self.options.impl

    def subscribe(self) -> list:
        """The three wildcard subscriptions every unit shares."""
        k, s = self.keys, self.session
        return [
            s.declare_subscriber(k.odom("*"), self.sensors),
            s.declare_subscriber(k.sonar("*"), self.sensors),
            s.declare_subscriber(k.arbiter_status("*"), self.verdicts),
        ]

    def reject(self, key: str, why: str) -> None:
        """Count a refused message on the inbox it came through."""
        (self.verdicts if key.endswith("/arbiter/status") else self.sensors).reject(key, why)

    def add(self, unit: dict):
        """Start serving ``unit["robot"]``: its behaviour, RobotInfo, publisher and tokens;
        None if the process stops first."""
        robot, name = unit["robot"], self.name
        behaviour = behaviour_of(replace(self.options, robot=robot, seed=unit.get("seed")))
        info = bus.fetch_until(self.session, self.keys.robot_info(robot), RobotInfo, self.stop)
        if info is None:
            return None
        behaviour.setup(info)
        bnode = BehaviourNode(behaviour, robot, reject=self.reject)
        pub = bus.publisher(self.session, self.keys.desire(robot, name))
        bnode.start(info, pub)
        self.dispatch.add(robot, bnode)
        held = contextlib.ExitStack()
        alive = (self.keys.alive(f"{name}.{robot}"), self.keys.alive_behaviour(robot, name))
        held.enter_context(node.tokens(self.session, *alive))
        log.info("%s live for %s (seed %s)", name, robot, unit.get("seed"))
        return bnode, pub, held

    def drop(self, robot: str, handle) -> None:
        """Stop serving ``robot``: tokens first (the arbiter stops waiting), then the node."""
        bnode, pub, held = handle
        held.close()
        self.dispatch.remove(robot)
        bnode.close()
        bnode.behaviour.terminate()
        pub.undeclare()


def main(
    bus_cfg: bus.BusConfig,
    options: RunnerOptions,
    units: dict[str, dict],
    units_file: str | None,
    stop: threading.Event | None = None,
) -> int:
    """Serve the units until ``stop`` is set."""
    stop = stop or threading.Event()
    with bus.open_session(bus_cfg) as session:
        host = BehaviourFleet(session, bus_cfg.keys, options, stop)
        subs = host.subscribe()
        log.info("%s fleet (%s) up", host.name, options.impl)
        fleet.serve(
            stop, fleet.UnitSource(units, units_file), fleet.Reconciler(host.add, host.drop)
        )
        for sub in subs:
            sub.undeclare()
        log.info(
            "%s fleet stopping: %d rejected, %d for robots not served",
            host.name,
            host.sensors.rejected + host.verdicts.rejected,
            host.dispatch.ignored,
        )
    return 0


def cli(argv: list[str]) -> int:
    """``brooks fleet behaviour IMPL ...``; an unknown IMPL or a bad flag exits 2."""
    parser = node.parser(
        "brooks fleet behaviour", "run one registered behaviour for many robots", "behaviour"
    )
    parser.add_argument("impl", help=f"registered behaviour ({', '.join(registered())})")
    parser.add_argument("--name", default="", help="service name (default IMPL)")
    parser.add_argument("--priority", type=int, default=None, help="default: the class's")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    fleet.add_unit_args(parser)
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    params = impl_params(args, parser)
    name = args.name or args.impl
    try:
        check_chunk(name, "name")
    except ValueError as exc:
        parser.error(str(exc))
    units = fleet.units_from_args(args, parser)
    bus_cfg.role = bus.auth.behaviour_role(name)
    if bus_cfg.credentials and not bus.auth.has_secret(bus_cfg.credentials, bus_cfg.role):
        parser.error(f"no credentials for behaviour {name!r} in {bus_cfg.credentials}")
    options = RunnerOptions(impl=args.impl, name=name, priority=args.priority, params=params)
    try:
        behaviour_of(options)  # bad parameters fail here, before joining the bus
    except ValueError as exc:
        parser.error(str(exc))
    return node.run(args, main, bus_cfg, options, units, args.units)
