"""The behaviour runner: any registered Behaviour class as a Zenoh service.

``brooks behaviour IMPL [--name NAME] [--robot r0] [--priority P] [--param KEY=VALUE ...]
[--seed S]``. It subscribes to ``<ns>/<robot>/odom`` and ``sonar``, fetches ``RobotInfo`` from
``<ns>/<robot>/info`` (retrying until the simulator answers), then declares its liveliness
tokens ``<ns>/alive/<NAME>.<robot>`` and ``<ns>/<robot>/alive/behaviour/<NAME>``: "live" means
"will answer". Each tick for which it holds both odom and sonar it steps the behaviour and
publishes ``<ns>/<robot>/desire/<NAME>``, an explicit no-opinion Desire included, stamped with
the sonar's run ``epoch``; this runs in the subscriber callback (``BehaviourNode``), the main
thread only waits for stop.

Odom and sonar pass one ``brooks.ticks.TickGate``: another epoch well into its run, or a tick
implausibly far ahead, is dropped and counted; a new epoch (the first message, a reset, a
restarted simulator) drops the pending pairs and calls ``behaviour.initialise()`` before the new
run's first tick is answered. Nothing from the wire can silence the runner for good: a forged
far-future tick that got past the gate is forgotten as soon as the real ticks go on (``Pairer``).

It also subscribes to ``<ns>/<robot>/arbiter/status`` (through the same gate; a refused status
is counted like any other message): when ``brooks.behaviour.PreemptWatch`` says a higher
priority took the control this behaviour had while it still had an opinion, the runner logs
"NAME: pre-empted by X at tick K" and calls ``behaviour.preempted(X)``. A behaviour's exception
in ``initialise`` or ``preempted`` is logged and counted; it never stops the runner.
"""

from __future__ import annotations

import logging
import sys
import threading
from dataclasses import dataclass, field

from brooks import bus, node
from brooks.behaviour import (
    Behaviour,
    Observation,
    PreemptWatch,
    make_behaviour,
    metrics,
    no_opinion,
    parse_value,
    registered,
)
from brooks.keys import check_chunk
from brooks.messages import ArbiterStatus, Odom, RobotInfo, Sonar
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


def behaviour_of(options: RunnerOptions) -> Behaviour:
    """The behaviour ``options`` describe, by ``make_behaviour`` (KeyError for an unknown IMPL,
    ValueError for bad parameters)."""
    name = options.name or options.impl
    return make_behaviour(
        options.impl, name=name, priority=options.priority, params=options.params, seed=options.seed
    )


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


class BehaviourNode:
    """The Zenoh adapter of one behaviour: steps it on each complete (odom, sonar) pair and
    publishes its desire; tells it when the arbiter's status shows it was pre-empted.

    Called on Zenoh's thread (``Inbox`` ``on_message``), so the desire leaves without waking a
    second thread; the lock serialises the callbacks, which may run on different threads.
    Messages before ``start`` (RobotInfo not yet known) and after ``close`` are dropped. Every
    message passes the gate first; ``NEW`` starts the behaviour afresh (``initialise``).
    """

    FAILURES_SHOWN = 10
    """Hook failures logged in full; after that only every hundredth."""

    def __init__(self, behaviour: Behaviour, robot: str, reject=None):
        self.behaviour, self.robot = behaviour, robot
        self.info: RobotInfo | None = None
        self.pub = None
        self.pairer = Pairer()
        self.gate = TickGate()
        self.watch = PreemptWatch(behaviour.name)
        self.reject = reject  # (key, reason) -> None: counts a refused message (Inbox.reject)
        self.runs = 0  # runs started (initialise calls)
        self.failures = 0  # update calls that raised
        self.preemptions = 0  # preempted calls made
        self.hook_failures = 0  # initialise or preempted calls that raised
        self.bad_reports = 0  # reports refused (``metrics``): the desire went without
        self.status_tick = -1  # newest ArbiterStatus tick of this run
        self.lock = threading.Lock()

    def start(self, info: RobotInfo, pub) -> None:
        """Begin answering: the robot's model is known and the desire publisher is ready."""
        with self.lock:
            self.info, self.pub = info, pub

    def close(self) -> None:
        """Stop answering (shutdown): later messages are dropped."""
        with self.lock:
            self.pub = None

    def __call__(self, key: str, msg) -> None:
        """One decoded Odom, Sonar or ArbiterStatus from the wire."""
        with self.lock:
            if self.pub is None:
                return
            if msg.robot != self.robot:
                self._reject(key, f"for robot {msg.robot!r}")
                return
            verdict = self.gate.admit(msg.epoch, msg.tick)
            if verdict == NEW:
                self.start_run()
            elif verdict != OK:
                self._reject(key, f"{verdict} tick {msg.tick} of epoch {msg.epoch}")
                return
            if isinstance(msg, ArbiterStatus):
                self.judge(msg)
                return
            pair = self.pairer.add(msg)
            if pair is not None:
                bus.put(self.pub, self.step(*pair))

    def _reject(self, key: str, reason: str) -> None:
        if self.reject is not None:
            self.reject(key, reason)

    def start_run(self) -> None:
        """A new run: pending pairs, the spell of control and the behaviour's per-run state go
        (``initialise``; a bug is logged)."""
        self.runs += 1
        self.pairer.reset()
        self.watch.reset()
        self.status_tick = -1
        try:
            self.behaviour.initialise()
        except Exception:
            self._hook_failed("initialise")

    def judge(self, status: ArbiterStatus) -> None:
        """One tick's arbiter verdict: call ``preempted(by)`` when ``PreemptWatch`` says so."""
        if status.tick <= self.status_tick:
            return  # a duplicate or a late one: the newer verdict stands
        self.status_tick = status.tick
        name = self.behaviour.name
        active = any(b.name == name and b.active for b in status.behaviours)
        by = self.watch.see(status.winner, active)
        if by is None:
            return
        self.preemptions += 1
        log.info("%s: pre-empted by %s at tick %d", name, by, status.tick)
        try:
            self.behaviour.preempted(by)
        except Exception:
            self._hook_failed("preempted")

    def _hook_failed(self, hook: str) -> None:
        self.hook_failures += 1
        n = self.hook_failures
        if n <= self.FAILURES_SHOWN or n % 100 == 0:
            log.exception("%s: %s failed (#%d)", self.behaviour.name, hook, n)

    def step(self, odom: Odom, sonar: Sonar):
        """The Desire answering ``sonar.tick`` (no opinion when the behaviour has none or fails)."""
        b, robot, name = self.behaviour, self.robot, self.behaviour.name
        report = []
        try:
            b.report = {}  # a number not set this tick is not sent
            wish = b.update(Observation.from_messages(self.info, odom, sonar))
            report = self.report_of(b)
            if wish is not None:
                return wish.to_desire(
                    robot, name, sonar.tick, sonar.t, b.priority, b.state, sonar.epoch, report
                )
        except Exception:  # a behaviour bug costs one tick, not the service
            self.failures += 1
            if self.failures <= self.FAILURES_SHOWN or self.failures % 100 == 0:
                log.exception("%s: update failed (#%d)", name, self.failures)
        return no_opinion(
            robot, name, sonar.tick, sonar.t, b.priority, b.state, sonar.epoch, report
        )

    def report_of(self, b: Behaviour) -> list:
        """``b.report`` as wire Metrics; a bad one is logged, counted and not sent."""
        try:
            return metrics(b.report)
        except ValueError as exc:
            self.bad_reports += 1
            if self.bad_reports <= self.FAILURES_SHOWN or self.bad_reports % 100 == 0:
                log.warning("%s: report not sent (#%d): %s", b.name, self.bad_reports, exc)
            return []


def main(
    bus_cfg: bus.BusConfig, options: RunnerOptions, stop: threading.Event | None = None
) -> int:
    """Run one behaviour until ``stop`` is set."""
    stop = stop or threading.Event()
    behaviour = behaviour_of(options)
    name, robot, keys = behaviour.name, options.robot, bus_cfg.keys
    bnode = BehaviourNode(behaviour, robot)
    sensors = bus.Inbox((Odom, Sonar), name=f"{name}.{robot}", on_message=bnode)
    verdicts = bus.Inbox(ArbiterStatus, name=f"{name}.{robot}", on_message=bnode)
    status_key = keys.arbiter_status(robot)
    bnode.reject = lambda key, why: (verdicts if key == status_key else sensors).reject(key, why)
    with bus.open_session(bus_cfg) as session:
        subs, info = bus.join_robot(session, keys, robot, sensors, stop)
        if info is None:
            return 0
        behaviour.setup(info)  # initialise() follows on the first message (a new run)
        bnode.start(info, bus.publisher(session, keys.desire(robot, name)))
        subs.append(session.declare_subscriber(status_key, verdicts))
        alive = (keys.alive(f"{name}.{robot}"), keys.alive_behaviour(robot, name))
        with node.tokens(session, *alive):
            log.info(
                "%s (%s, priority %d) live for %s", name, options.impl, behaviour.priority, robot
            )
            while not stop.wait(0.5):
                pass
            bnode.close()
            behaviour.terminate()
        for sub in subs:
            sub.undeclare()
    return 0


def impl_params(args, parser) -> dict:
    """The registered behaviour ``args.impl`` names and its ``--param KEY=VALUE`` keyword
    arguments, checked (a bad one exits 2 through ``parser.error``)."""
    if args.impl not in registered():
        parser.error(f"unknown behaviour {args.impl!r}; registered: {', '.join(registered())}")
    params = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            parser.error(f"--param {item!r}: expected KEY=VALUE")
        params[key] = parse_value(value)
    return params


def cli(argv: list[str]) -> int:
    """``brooks behaviour IMPL ...``; unknown IMPL or bad flags exit 2."""
    parser = node.parser(
        "brooks behaviour", "run one registered behaviour as a service", "behaviour"
    )
    parser.add_argument("impl", help=f"registered behaviour ({', '.join(registered())})")
    parser.add_argument("--name", default="", help="service name (default IMPL)")
    parser.add_argument("--robot", default="r0", help="the robot it drives")
    parser.add_argument("--priority", type=int, default=None, help="default: the class's")
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="constructor keyword argument (repeatable)",
    )
    parser.add_argument(
        "--seed", type=int, default=None, help="random seed, if the class takes one"
    )
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    params = impl_params(args, parser)
    name = args.name or args.impl
    try:
        check_chunk(name, "name")
        check_chunk(args.robot, "robot")
    except ValueError as exc:
        parser.error(str(exc))
    bus_cfg.role = bus.auth.behaviour_role(name)  # a locked router lets it speak only as itself
    if bus_cfg.credentials and not bus.auth.has_secret(bus_cfg.credentials, bus_cfg.role):
        parser.error(
            f"no credentials for behaviour {name!r} in {bus_cfg.credentials} "
            f"(brooks credentials DIR makes one for every registered behaviour)"
        )
    options = RunnerOptions(
        impl=args.impl,
        name=name,
        robot=args.robot,
        priority=args.priority,
        params=params,
        seed=args.seed,
    )
    try:
        behaviour_of(options)  # bad parameters fail here, before joining the bus
    except ValueError as exc:
        parser.error(str(exc))
    return node.run(args, main, bus_cfg, options)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
