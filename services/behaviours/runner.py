"""The behaviour runner: any registered Behaviour class as a Zenoh service.

``brooks behaviour IMPL [--name NAME] [--robot r0] [--priority P] [--param KEY=VALUE ...]
[--seed S]``. It subscribes to ``<ns>/<robot>/odom`` and ``sonar``, fetches ``RobotInfo`` from
``<ns>/<robot>/info`` (retrying until the simulator answers), then declares its liveliness
tokens ``<ns>/alive/<NAME>.<robot>`` and ``<ns>/<robot>/alive/behaviour/<NAME>``: "live" means
"will answer". Each tick for which it holds both odom and sonar it steps the behaviour and
publishes ``<ns>/<robot>/desire/<NAME>``, an explicit no-opinion Desire included, stamped with
the sonar's run ``epoch``; this runs in the subscriber callback (``Stepper``), the main thread
only waits for stop.

Odom and sonar pass one ``brooks.ticks.TickGate``: another epoch well into its run, or a tick
implausibly far ahead, is dropped and counted; a new epoch (the first message, a reset, a
restarted simulator) drops the pending pairs and calls ``behaviour.initialise()`` before the new
run's first tick is answered. Nothing from the wire can silence the runner for good: a forged
far-future tick that got past the gate is forgotten as soon as the real ticks go on (``Pairer``).
"""

from __future__ import annotations

import argparse
import ast
import inspect
import logging
import signal
import sys
import threading
from dataclasses import dataclass, field

from brooks import bus as zbus
from brooks.behaviour import Behaviour, Observation, load_behaviour, no_opinion, registered
from brooks.keys import check_chunk
from brooks.logs import setup_logging
from brooks.messages import Odom, RobotInfo, Sonar
from brooks.ticks import NEW, OK, TickGate

log = logging.getLogger("brooks.behaviour")


@dataclass
class RunnerOptions:
    """What to run: the registered IMPL, its service name, robot, priority and parameters."""

    impl: str
    name: str = ""  # defaults to impl
    robot: str = "r0"
    priority: int | None = None  # None: the class default
    params: dict[str, object] = field(default_factory=dict)
    seed: int | None = None  # passed on only if the class takes a ``seed``


class Pairer:
    """Pairs odom and sonar of the same tick; the newest complete tick wins, older are dropped.

    Memory is bounded: at most ``KEEP`` unpaired messages per stream. A message up to ``STALE``
    ticks older than the newest pair is stale (or a duplicate) and dropped; one further behind
    means the newest pair was not believable (a forged tick ahead that got past the gate): the
    pairer starts over rather than stay silent until the clock catches up. The simulator
    publishes in order, so a real message is never more than a tick or two late.
    """

    KEEP = 8
    STALE = 4

    def __init__(self):
        self.odom: dict[int, Odom] = {}
        self.sonar: dict[int, Sonar] = {}
        self.last_tick = -1  # newest tick handed out

    def reset(self) -> None:
        """Forget everything (a new run starts)."""
        self.odom.clear()
        self.sonar.clear()
        self.last_tick = -1

    def add(self, msg) -> tuple[Odom, Sonar] | None:
        """Add an Odom or Sonar; return the (odom, sonar) pair once both are in for its tick."""
        tick = msg.tick
        if tick <= self.last_tick:
            if self.last_tick - tick <= self.STALE:
                return None  # stale or duplicate
            self.reset()  # the newest pair was implausible: follow the stream we get
        (self.odom if isinstance(msg, Odom) else self.sonar)[tick] = msg
        if tick in self.odom and tick in self.sonar:
            pair = (self.odom.pop(tick), self.sonar.pop(tick))
            self.last_tick = tick
            for d in (self.odom, self.sonar):
                for k in [k for k in d if k <= tick]:
                    del d[k]
            return pair
        for d in (self.odom, self.sonar):  # bound memory when one stream stops
            while len(d) > self.KEEP:
                del d[min(d)]
        return None


def build(options: RunnerOptions) -> Behaviour:
    """Instantiate the behaviour class with its parameters (KeyError for unknown IMPL)."""
    cls = load_behaviour(options.impl)
    kwargs = dict(options.params)
    if options.seed is not None and "seed" in inspect.signature(cls.__init__).parameters:
        kwargs.setdefault("seed", options.seed)
    return cls(name=options.name or options.impl, priority=options.priority, **kwargs)


class Stepper:
    """Steps the behaviour on each complete (odom, sonar) pair and publishes its desire.

    Called on Zenoh's thread (``Inbox`` ``on_message``), so the desire leaves without waking a
    second thread; the lock serialises the odom and sonar callbacks, which may run on different
    threads. Messages before ``start`` (RobotInfo not yet known) and after ``close`` are dropped.
    Every message passes the gate first; ``NEW`` starts the behaviour afresh (``initialise``).
    """

    def __init__(self, behaviour: Behaviour, robot: str, reject=None):
        self.behaviour, self.robot = behaviour, robot
        self.info: RobotInfo | None = None
        self.pub = None
        self.pairer = Pairer()
        self.gate = TickGate()
        self.reject = reject  # (key, reason) -> None: counts a refused message (Inbox.reject)
        self.runs = 0  # runs started (initialise calls)
        self.failures = 0
        self.lock = threading.Lock()

    def start(self, info: RobotInfo, pub) -> None:
        with self.lock:
            self.info, self.pub = info, pub

    def close(self) -> None:
        with self.lock:
            self.pub = None

    def __call__(self, key: str, msg) -> None:
        with self.lock:
            if self.pub is None:
                return
            if msg.robot != self.robot:
                self._reject(key, f"for robot {msg.robot!r}")
                return
            verdict = self.gate.admit(msg.epoch, msg.tick)
            if verdict == NEW:
                self.pairer.reset()
                self.start_run()
            elif verdict != OK:
                self._reject(key, f"{verdict} tick {msg.tick} of epoch {msg.epoch}")
                return
            pair = self.pairer.add(msg)
            if pair is not None:
                zbus.put(self.pub, self.step(*pair))

    def _reject(self, key: str, reason: str) -> None:
        if self.reject is not None:
            self.reject(key, reason)

    def start_run(self) -> None:
        """A new run: the behaviour's per-run state goes (``initialise``; a bug is logged)."""
        self.runs += 1
        try:
            self.behaviour.initialise()
        except Exception:
            log.exception("%s: initialise failed", self.behaviour.name)

    def step(self, odom: Odom, sonar: Sonar):
        """The Desire answering ``sonar.tick`` (no opinion when the behaviour has none or fails)."""
        b, robot, name = self.behaviour, self.robot, self.behaviour.name
        try:
            wish = b.update(Observation.from_messages(self.info, odom, sonar))
            if wish is not None:
                return wish.to_desire(
                    robot, name, sonar.tick, sonar.t, b.priority, b.state, sonar.epoch
                )
        except Exception:  # a behaviour bug costs one tick, not the service
            self.failures += 1
            if self.failures <= 10 or self.failures % 100 == 0:
                log.exception("%s: update failed (#%d)", name, self.failures)
        return no_opinion(robot, name, sonar.tick, sonar.t, b.priority, b.state, sonar.epoch)


def main(bus: zbus.BusConfig, options: RunnerOptions, stop: threading.Event | None = None) -> int:
    """Run one behaviour until ``stop`` is set."""
    stop = stop or threading.Event()
    behaviour = build(options)
    name, robot, keys = behaviour.name, options.robot, bus.keys
    stepper = Stepper(behaviour, robot)
    inbox = zbus.Inbox((Odom, Sonar), name=f"{name}.{robot}", on_message=stepper)
    stepper.reject = inbox.reject
    with zbus.open_session(bus) as session:
        subs, info = zbus.join_robot(session, keys, robot, inbox, stop)
        if info is None:
            return 0
        behaviour.setup(info)  # initialise() follows on the first message (a new run)
        stepper.start(info, zbus.publisher(session, keys.desire(robot, name)))
        tokens = [
            session.liveliness().declare_token(keys.alive(f"{name}.{robot}")),
            session.liveliness().declare_token(keys.alive_behaviour(robot, name)),
        ]
        log.info("%s (%s, priority %d) live for %s", name, options.impl, behaviour.priority, robot)
        while not stop.wait(0.5):
            pass
        stepper.close()
        behaviour.terminate()
        for tok in tokens:
            tok.undeclare()
        for sub in subs:
            sub.undeclare()
    return 0


def parse_value(text: str):
    """A --param value: a Python literal (number, bool, string) or else the raw text."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        low = text.lower()
        return {"true": True, "false": False}.get(low, text)


def cli(argv: list[str]) -> int:
    """``brooks behaviour IMPL ...``; unknown IMPL or bad flags exit 2."""
    parser = argparse.ArgumentParser(
        prog="brooks behaviour", description="run one registered behaviour as a service"
    )
    parser.add_argument("impl", help=f"registered behaviour ({', '.join(registered())})")
    parser.add_argument("--name", default="", help="service name (default IMPL)")
    parser.add_argument("--robot", default="r0")
    parser.add_argument("--priority", type=int, default=None)
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="constructor keyword argument (repeatable)",
    )
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--log-level", default="INFO")
    zbus.add_bus_args(parser)
    args = parser.parse_args(argv)
    bus = zbus.bus_from_args(args, parser)
    if args.impl not in registered():
        parser.error(f"unknown behaviour {args.impl!r}; registered: {', '.join(registered())}")
    params = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            parser.error(f"--param {item!r}: expected KEY=VALUE")
        params[key] = parse_value(value)
    name = args.name or args.impl
    try:
        check_chunk(name, "name")
        check_chunk(args.robot, "robot")
    except ValueError as exc:
        parser.error(str(exc))
    options = RunnerOptions(
        impl=args.impl,
        name=name,
        robot=args.robot,
        priority=args.priority,
        params=params,
        seed=args.seed,
    )
    try:
        build(options)  # bad parameters fail here, before joining the bus
    except (TypeError, ValueError) as exc:
        parser.error(f"{args.impl}: bad parameters: {exc}")
    setup_logging(args.log_level)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    return main(bus, options, stop)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
