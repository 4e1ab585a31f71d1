"""The arbiter service: collects the behaviours' desires per tick, resolves them, commands.

``brooks arbiter [--robot r0] [--deadline S]``. It learns the mode and ``dt`` from WorldInfo at
``<ns>/world``, tracks live behaviours (``<ns>/<robot>/alive/behaviour/*``), and for each sonar
tick k resolves as soon as every live behaviour has answered k, or at the deadline (default
1.0 s wall in lock-step, half a control period in real time). Only desires for tick k from
behaviours live at that moment count; none means a stop command (v = 0, rot_vel = 0), never the
last command repeated. It publishes ``<ns>/<robot>/cmd`` (source "arbiter") and
``<ns>/<robot>/arbiter/status``, and holds ``<ns>/alive/arbiter.<robot>`` and
``<ns>/<robot>/alive/controller/arbiter`` (declared once it is ready to answer).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time
from dataclasses import dataclass

from brooks import bus as zbus
from brooks.keys import check_chunk, last_chunk
from brooks.logs import setup_logging
from brooks.messages import ArbiterStatus, BehaviourStatus, Command, Desire, Sonar, WorldInfo
from services.arbiter.resolver import Resolution, resolve

log = logging.getLogger("brooks.arbiter")

LOCKSTEP_DEADLINE_S = 1.0


@dataclass
class ArbiterOptions:
    robot: str = "r0"
    deadline: float | None = None  # s wall; None: 1.0 in lock-step, dt / 2 in real time


class Arbiter:
    """The per-tick bookkeeping, without Zenoh: feed it sonar ticks and desires, ask what is due.

    ``now`` arguments are wall-clock seconds (``time.monotonic()``); ``live`` is the set of
    behaviour names whose liveliness tokens are up.
    """

    def __init__(self, robot: str, deadline: float):
        self.robot = robot
        self.deadline = deadline
        self.open: dict[int, tuple[float, float]] = {}  # tick -> (sim t, wall deadline)
        self.desires: dict[int, dict[str, Desire]] = {}  # tick -> name -> desire
        self.resolved = -1  # newest tick resolved
        self.seen: dict[str, tuple[int, str]] = {}  # name -> (priority, state) last heard

    def on_sonar(self, tick: int, t: float, now: float) -> None:
        if tick > self.resolved and tick not in self.open:
            self.open[tick] = (t, now + self.deadline)

    def on_desire(self, name: str, desire: Desire) -> bool:
        """Store a desire; False (ignored) when it is for a tick already resolved."""
        if desire.robot != self.robot or desire.tick <= self.resolved:
            return False
        self.desires.setdefault(desire.tick, {})[name] = desire
        self.seen[name] = (desire.priority, desire.state)
        return True

    def due(self, now: float, live: set[str]) -> list[Verdict]:
        """Resolve every open tick that is complete or past its deadline, oldest first.

        A newer open tick makes older ones due at once: their moment has passed.
        """
        out = []
        for tick in sorted(self.open):
            t, deadline = self.open[tick]
            got = self.desires.get(tick, {})
            newer = any(k > tick for k in self.open)
            if not (newer or now >= deadline or live <= set(got)):
                break
            out.append(self._resolve(tick, t, live))
        return out

    def _resolve(self, tick: int, t: float, live: set[str]) -> Verdict:
        got = {n: d for n, d in self.desires.get(tick, {}).items() if n in live}
        res = resolve(got.values())
        cmd = res.command(self.robot, tick, t, source="arbiter")
        verdict = Verdict(cmd, res, got, frozenset(live), dict(self.seen))
        self.resolved = tick
        for d in (self.open, self.desires):
            for k in [k for k in d if k <= tick]:
                del d[k]
        return verdict


@dataclass
class Verdict:
    """One resolved tick: its command, and what its status is built from.

    The status is built on demand (``status()``), after the command has left: nothing waits
    for it, so it stays off the control loop's critical path.
    """

    cmd: Command  # carries the robot, tick and sim time
    res: Resolution
    got: dict[str, Desire]  # the desires that counted
    live: frozenset[str]
    seen: dict[str, tuple[int, str]]  # name -> (priority, state) last heard

    def status(self) -> ArbiterStatus:
        rows = []
        for name in sorted(self.live | set(self.seen)):
            prio, state = self.seen.get(name, (0, ""))
            d = self.got.get(name)
            rows.append(
                BehaviourStatus(
                    name=name,
                    priority=d.priority if d else prio,
                    state=d.state if d else state,
                    alive=name in self.live,
                    answered=d is not None,
                    active=name in self.res.active,
                    suppressed=name in self.res.suppressed,
                )
            )
        cmd = self.cmd
        return ArbiterStatus(
            robot=cmd.robot,
            tick=cmd.tick,
            t=cmd.t,
            winner=self.res.winner,
            behaviours=rows,
            cmd=self.cmd,
        )


def default_deadline(world: WorldInfo) -> float:
    """s wall: 1.0 in lock-step; half a control period in real time."""
    return LOCKSTEP_DEADLINE_S if world.mode == "lockstep" else world.dt / 2.0


class Desk:
    """The Zenoh side of an ``Arbiter``: files each message and publishes what is due at once.

    Called on Zenoh's thread (``Inbox`` ``on_message``), so the command leaves as the last desire
    arrives, without waking a second thread; the main thread calls ``tick`` every 10 ms for
    deadlines and liveliness changes. The lock serialises the two and keeps commands in order.
    """

    def __init__(self, live: zbus.Liveliness):
        self.live = live
        self.arb: Arbiter | None = None
        self.pubs = None
        self.lock = threading.Lock()

    def start(self, arb: Arbiter, cmd_pub, status_pub) -> None:
        with self.lock:
            self.arb, self.pubs = arb, (cmd_pub, status_pub)

    def close(self) -> None:
        with self.lock:
            self.arb = None

    def __call__(self, key: str, msg) -> None:
        with self.lock:
            if self.arb is None:
                return
            if isinstance(msg, Sonar):
                self.arb.on_sonar(msg.tick, msg.t, time.monotonic())
            elif not self.arb.on_desire(last_chunk(key), msg):
                return  # ignored: nothing new can be due
            self._publish_due()

    def tick(self) -> None:
        with self.lock:
            if self.arb is not None:
                self._publish_due()

    def _publish_due(self) -> None:
        for verdict in self.arb.due(time.monotonic(), self.live.names):
            zbus.put(self.pubs[0], verdict.cmd)
            zbus.put(self.pubs[1], verdict.status())


def main(bus: zbus.BusConfig, options: ArbiterOptions, stop: threading.Event | None = None) -> int:
    """Arbitrate for one robot until ``stop`` is set."""
    stop = stop or threading.Event()
    keys, robot = bus.keys, options.robot
    with zbus.open_session(bus) as session:
        live = zbus.Liveliness(session, keys.alive_behaviours(robot))
        desk = Desk(live)
        inbox = zbus.Inbox((Sonar, Desire), name=f"arbiter.{robot}", on_message=desk)
        subs = [
            session.declare_subscriber(keys.sonar(robot), inbox),
            session.declare_subscriber(keys.desires(robot), inbox),
        ]
        world = zbus.fetch_until(session, keys.world(), WorldInfo, stop)
        if world is None:
            return 0
        deadline = options.deadline if options.deadline is not None else default_deadline(world)
        desk.start(
            Arbiter(robot, deadline),
            zbus.publisher(session, keys.cmd(robot)),
            zbus.publisher(session, keys.arbiter_status(robot)),
        )
        tokens = [
            session.liveliness().declare_token(keys.alive(f"arbiter.{robot}")),
            session.liveliness().declare_token(keys.alive_controller(robot, "arbiter")),
        ]
        log.info(
            "arbiter for %s live (%s, dt %.3f s, deadline %.3f s)",
            robot,
            world.mode,
            world.dt,
            deadline,
        )
        while not stop.wait(0.01):
            desk.tick()
        desk.close()
        for tok in tokens:
            tok.undeclare()
        live.undeclare()
        for sub in subs:
            sub.undeclare()
    return 0


def cli(argv: list[str]) -> int:
    """``brooks arbiter [--robot r0] [--deadline S]``; bad flags exit 2."""
    parser = argparse.ArgumentParser(
        prog="brooks arbiter", description="resolve the behaviours' desires into commands"
    )
    parser.add_argument("--robot", default="r0")
    parser.add_argument(
        "--deadline",
        type=float,
        default=None,
        help="s wall per tick (default 1.0 lock-step, dt/2 real time)",
    )
    parser.add_argument("--log-level", default="INFO")
    zbus.add_bus_args(parser)
    args = parser.parse_args(argv)
    bus = zbus.bus_from_args(args, parser)
    try:
        check_chunk(args.robot, "robot")
    except ValueError as exc:
        parser.error(str(exc))
    if args.deadline is not None and not 0.0 < args.deadline <= 60.0:
        parser.error("--deadline must be in (0, 60] s")
    setup_logging(args.log_level)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    return main(bus, ArbiterOptions(robot=args.robot, deadline=args.deadline), stop)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
