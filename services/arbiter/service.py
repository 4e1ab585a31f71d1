"""The arbiter service: collects the behaviours' desires per tick, resolves them, commands.

``brooks arbiter [--robot r0] [--deadline S] [--require NAME[,NAME...]]``. It learns the mode and
``dt`` from WorldInfo at ``<ns>/world``, tracks live behaviours
(``<ns>/<robot>/alive/behaviour/*``), and for each sonar tick k resolves as soon as every live
behaviour has answered k, or at the deadline (default 1.0 s wall in lock-step, half a control
period in real time). Only desires for tick k of the current run epoch from behaviours live at
that moment count; none means a stop command (v = 0, rot_vel = 0), never the last command
repeated; so does a required behaviour (``--require``) that is not live or has not answered.
It publishes ``<ns>/<robot>/cmd`` (source "arbiter") and ``<ns>/<robot>/arbiter/status``, both
with the run's epoch, and holds ``<ns>/alive/arbiter.<robot>`` and
``<ns>/<robot>/alive/controller/arbiter`` (declared once it is ready to answer). The rules are
``brooks.services.arbiter.book``'s; this module is the Zenoh side. Refused messages (a bad or extra
behaviour name, another robot, an old epoch, an implausible tick) are counted by the Inbox.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from dataclasses import dataclass

from brooks.services.arbiter.book import MAX_BEHAVIOURS, Arbiter, Verdict

from brooks import bus, node
from brooks.keys import check_chunk, last_chunk
from brooks.logs import clip
from brooks.messages import Desire, Sonar, WorldInfo
from brooks.ticks import NEW, OK

__all__ = ["Arbiter", "ArbiterNode", "ArbiterOptions", "Verdict", "cli", "default_deadline", "main"]

log = logging.getLogger("brooks.arbiter")

LOCKSTEP_DEADLINE_S = 1.0
"""s wall: how long a lock-step tick waits for its desires by default."""


@dataclass
class ArbiterOptions:
    """The service's settings; the CLI flags map one to one."""

    robot: str = "r0"
    deadline: float | None = None  # s wall; None: 1.0 in lock-step, dt / 2 in real time
    require: tuple[str, ...] = ()  # behaviours without which the robot is stopped


def default_deadline(world: WorldInfo) -> float:
    """s wall: 1.0 in lock-step; half a control period in real time."""
    return LOCKSTEP_DEADLINE_S if world.mode == "lockstep" else world.dt / 2.0


class ArbiterNode:
    """The Zenoh side of an ``Arbiter``: files each message and publishes what is due at once.

    Called on Zenoh's thread (``Inbox`` ``on_message``), so the command leaves as the last desire
    arrives, without waking a second thread; the main thread calls ``tick`` every 10 ms for
    deadlines and liveliness changes. The lock serialises the two and keeps commands in order.
    """

    def __init__(self, live: bus.Liveliness, reject=None):
        self.live = live
        self.reject = reject  # (key, reason) -> None: counts a refused message (Inbox.reject)
        self.arb: Arbiter | None = None
        self.pubs = None
        self.lock = threading.Lock()
        self.status_errors = 0

    def start(self, arb: Arbiter, cmd_pub, status_pub) -> None:
        """Begin arbitrating with ``arb``, publishing commands and status on these publishers."""
        with self.lock:
            self.arb, self.pubs = arb, (cmd_pub, status_pub)

    def close(self) -> None:
        """Stop: messages that arrive from now on are ignored, nothing more is published."""
        with self.lock:
            self.arb = None

    def __call__(self, key: str, msg) -> None:
        with self.lock:
            arb = self.arb
            if arb is None:
                return
            if isinstance(msg, Sonar):
                if msg.robot != arb.robot:
                    self._reject(key, f"sonar for robot {msg.robot!r}")
                    return
                verdict = arb.on_sonar(msg.tick, msg.t, time.monotonic(), epoch=msg.epoch)
                if verdict not in (NEW, OK):
                    self._reject(key, f"{verdict} sonar: tick {msg.tick} epoch {msg.epoch}")
                    return
            elif not arb.on_desire(last_chunk(key), msg, time.monotonic()):
                if arb.refusal is not None:
                    self._reject(key, arb.refusal)
                return  # nothing new can be due
            self._publish_due()

    def _reject(self, key: str, reason: str) -> None:
        """Count a refused message through ``reject`` (the Inbox's counter), if there is one."""
        if self.reject is not None:
            self.reject(key, reason)

    def tick(self) -> None:
        """Publish whatever is due now (deadlines passed, behaviours gone); the main thread's."""
        with self.lock:
            if self.arb is not None:
                self._publish_due()

    def _publish_due(self) -> None:
        for verdict in self.arb.due(time.monotonic(), self.live.names):
            bus.put(self.pubs[0], verdict.cmd)
            try:
                bus.put(self.pubs[1], verdict.status())
            except Exception as exc:  # the status is information: it must not stop control
                self.status_errors += 1
                if self.status_errors <= 10 or self.status_errors % 100 == 0:
                    log.warning("status of tick %d not sent: %s", verdict.cmd.tick, clip(exc))


def main(
    bus_cfg: bus.BusConfig, options: ArbiterOptions, stop: threading.Event | None = None
) -> int:
    """Arbitrate for one robot until ``stop`` is set."""
    stop = stop or threading.Event()
    keys, robot = bus_cfg.keys, options.robot
    with bus.open_session(bus_cfg) as session:
        live = bus.Liveliness(session, keys.alive_behaviours(robot))
        arb_node = ArbiterNode(live)
        inbox = bus.Inbox((Sonar, Desire), name=f"arbiter.{robot}", on_message=arb_node)
        arb_node.reject = inbox.reject
        subs = [
            session.declare_subscriber(keys.sonar(robot), inbox),
            session.declare_subscriber(keys.desires(robot), inbox),
        ]
        world = bus.fetch_until(session, keys.world(), WorldInfo, stop)
        if world is None:
            return 0
        deadline = options.deadline if options.deadline is not None else default_deadline(world)
        arb_node.start(
            Arbiter(robot, deadline, options.require),
            bus.publisher(session, keys.cmd(robot)),
            bus.publisher(session, keys.arbiter_status(robot)),
        )
        alive = (keys.alive(f"arbiter.{robot}"), keys.alive_controller(robot, "arbiter"))
        with node.tokens(session, *alive):
            log.info(
                "arbiter for %s live (%s, dt %.3f s, deadline %.3f s, required: %s)",
                robot,
                world.mode,
                world.dt,
                deadline,
                ", ".join(options.require) or "none",
            )
            while not stop.wait(0.01):
                arb_node.tick()
            arb_node.close()
        live.undeclare()
        for sub in subs:
            sub.undeclare()
    return 0


def add_arbiter_flags(parser) -> None:
    """``--deadline`` and ``--require``: the flags of the one-robot arbiter and the fleet's."""
    parser.add_argument(
        "--deadline",
        type=node.number(float, 0.0, 60.0, open_low=True),
        default=None,
        help="s wall per tick, in (0, 60] (default 1.0 lock-step, dt/2 real time)",
    )
    parser.add_argument(
        "--require",
        action="append",
        default=[],
        metavar="NAME[,NAME...]",
        help="behaviours the robot must not drive without: while one is not live or has not "
        "answered a tick by its deadline, that tick's command is a stop (repeatable)",
    )


def require_from_args(args, parser) -> tuple[str, ...]:
    """The ``--require`` names, checked (a bad one, or more than ``MAX_BEHAVIOURS``, exits 2)."""
    require = tuple(dict.fromkeys(n for item in args.require for n in item.split(",") if n))
    try:
        for name in require:
            check_chunk(name, "--require name")
    except ValueError as exc:
        parser.error(str(exc))
    if len(require) > MAX_BEHAVIOURS:
        parser.error(f"--require: at most {MAX_BEHAVIOURS} names")
    return require


def cli(argv: list[str]) -> int:
    """``brooks arbiter [--robot r0] [--deadline S] [--require NAME[,NAME...]]``; bad flags
    exit 2."""
    parser = node.parser(
        "brooks arbiter", "resolve the behaviours' desires into commands", "arbiter"
    )
    parser.add_argument("--robot", default="r0")
    add_arbiter_flags(parser)
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    require = require_from_args(args, parser)
    try:
        check_chunk(args.robot, "robot")
    except ValueError as exc:
        parser.error(str(exc))
    options = ArbiterOptions(robot=args.robot, deadline=args.deadline, require=require)
    return node.run(args, main, bus_cfg, options)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
