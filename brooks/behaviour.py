"""The behaviour SDK: an abstract ``Behaviour``, its ``Observation`` in and its ``Wish`` out.

Users write ``from brooks.behaviour import Behaviour, Observation, Wish``. A behaviour is a pure
decision object (in the spirit of py_trees): it never touches Zenoh. The runner
(``brooks.services.behaviours.runner``) or the in-process loop (``brooks.launch.inprocess``)
feeds it observations and turns its wishes into ``brooks.messages.Desire``.

Lifecycle, in order (as in py_trees, a behaviour is told both when the run resets and when it
is pre-empted):

1. ``__init__(**config)``: configuration only (numbers, seeds); no I/O, no robot knowledge.
2. ``setup(info)``: once, with the robot's ``RobotInfo``, before the first tick.
3. ``initialise()``, the reset hook: before the first tick of every run. The runner calls it
   on the first message it admits and again whenever a new run epoch starts (the simulator was
   reset or restarted; ``brooks.ticks.TickGate`` says ``NEW``). Reset all per-run state here
   (timers, targets, odometry references): the new run's tick 0 follows at once.
4. ``update(obs) -> Wish | None``: every tick; pure, must not block; ``None`` = no opinion.
   It may also fill ``self.report`` (name -> float, e.g. ``{"error_m": -0.04}``): numbers the
   behaviour measured this tick, sent with its Desire (``Desire.report``, an explicit
   no-opinion one included) for the dashboard's plots and the record. The runner empties it
   before each ``update``, so a number not set this tick is not sent (a gap, never a stale
   value). At most ``MAX_REPORT`` (8) numbers, names ``[a-z][a-z0-9_]*`` of at most 32
   characters ending in their unit, finite values; a bad report is logged, counted and not
   sent, and the wish still is (``metrics``).
   ``preempted(by)``, the pre-emption hook (default no-op): before the next ``update`` when
   this behaviour had the control (it was the arbiter's winner) and a higher priority ``by``
   took it while this one still had an opinion; once per spell of control. Yielding (returning
   None) is not pre-emption. The rule is ``PreemptWatch``, shared by both launchers: the runner
   feeds it the robot's ``ArbiterStatus``, the in-process loop its resolver's result.
5. ``terminate()``: once at shutdown.

``required = True`` on a class marks a behaviour the robot must not drive without (avoid): the
supervisor passes it to ``brooks arbiter --require``, and while it is dead, stalled or late the
arbiter commands a stop.

Behaviours are found by name through the ``brooks.behaviours`` entry-point group.
"""

from __future__ import annotations

import ast
import inspect
import math
import numbers
from abc import ABC, abstractmethod
from dataclasses import dataclass
from importlib.metadata import entry_points

import numpy as np

from brooks.codec import DecodeError
from brooks.messages import Channel, Desire, Metric, Odom, RobotInfo, Sonar
from brooks.messages.control import MAX_REPORT, check_report

GROUP = "brooks.behaviours"
CHANNELS = ("vel", "heading", "rot_vel", "max_vel", "max_neg_vel", "max_rot_vel")


@dataclass
class Observation:
    """What a behaviour sees at one tick: one sonar sweep and the odometry of the same tick.

    Sonar ranges are m from each transducer's face (``== max_range`` means no echo); the
    transducer poses are in the robot frame (x forward, y left, m; heading rad, CCW).
    Odometry is the robot's own estimate (world frame, m, rad, m/s, rad/s).
    """

    tick: int
    t: float  # s
    ranges: np.ndarray  # m, one per transducer
    sonar_x: np.ndarray  # m
    sonar_y: np.ndarray  # m
    sonar_heading: np.ndarray  # rad
    max_range: float  # m
    x: float = 0.0  # m
    y: float = 0.0  # m
    theta: float = 0.0  # rad
    v: float = 0.0  # m/s
    w: float = 0.0  # rad/s
    stall: bool = False

    @classmethod
    def from_messages(cls, info: RobotInfo, odom: Odom, sonar: Sonar) -> Observation:
        """Pair one tick's Odom and Sonar with the robot's transducer poses."""
        return cls(
            tick=sonar.tick,
            t=sonar.t,
            ranges=np.asarray(sonar.ranges, dtype=float),
            sonar_x=np.asarray(info.sonar_x, dtype=float),
            sonar_y=np.asarray(info.sonar_y, dtype=float),
            sonar_heading=np.asarray(info.sonar_heading, dtype=float),
            max_range=sonar.max_range,
            x=odom.x,
            y=odom.y,
            theta=odom.theta,
            v=odom.v,
            w=odom.w,
            stall=odom.stall,
        )

    def echo_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Each reading's echo point in the robot frame, (x, y) m (no-echo rays included)."""
        ex = self.sonar_x + self.ranges * np.cos(self.sonar_heading)
        ey = self.sonar_y + self.ranges * np.sin(self.sonar_heading)
        return ex, ey

    def clearances(self, radius: float) -> np.ndarray:
        """Each echo's distance from the robot body (a circle of ``radius`` m), m.

        No-echo readings give ``inf``. This is the distance that matters for collisions:
        sonar ranges start at the transducer face, well inside a PeopleBot's 0.34 m radius.
        """
        ex, ey = self.echo_points()
        out = np.hypot(ex, ey) - radius
        out[self.ranges >= self.max_range] = math.inf
        return out


def _channel(value) -> tuple[float, float] | None:
    if value is None:
        return None
    if isinstance(value, (tuple, list)):
        v, s = value
        return float(v), float(s)
    return float(value), 1.0


@dataclass
class Wish:
    """A behaviour's desire for one tick, channel by channel.

    Each channel is None (no opinion), a value (strength 1.0) or ``(value, strength)`` with
    strength in [0, 1]. Units: ``vel`` m/s; ``heading`` rad, change from the current heading;
    ``rot_vel`` rad/s (excludes ``heading``); limits ``max_vel``, ``max_neg_vel`` (magnitude of
    the fastest reverse) m/s and ``max_rot_vel`` rad/s combine by the most restrictive.
    """

    vel: float | tuple[float, float] | None = None
    heading: float | tuple[float, float] | None = None
    rot_vel: float | tuple[float, float] | None = None
    max_vel: float | tuple[float, float] | None = None
    max_neg_vel: float | tuple[float, float] | None = None
    max_rot_vel: float | tuple[float, float] | None = None

    def __post_init__(self):
        for name in CHANNELS:
            setattr(self, name, _channel(getattr(self, name)))

    def to_desire(
        self,
        robot: str,
        name: str,
        tick: int,
        t: float,
        priority: int,
        state: str,
        epoch: int = 0,
        report: list[Metric] | None = None,
    ) -> Desire:
        """The wire form of this wish (``epoch``: the run mark of the sonar it answers;
        ``report``: the behaviour's numbers of this tick, see ``metrics``)."""
        chans = {}
        for c in CHANNELS:
            val = getattr(self, c)
            if val is not None:
                chans[c] = Channel(value=val[0], strength=min(max(val[1], 0.0), 1.0))
        return Desire(
            robot=robot,
            name=name,
            tick=tick,
            t=t,
            priority=priority,
            state=state,
            epoch=epoch,
            report=list(report or ()),
            **chans,
        )


def no_opinion(
    robot: str,
    name: str,
    tick: int,
    t: float,
    priority: int,
    state: str,
    epoch: int = 0,
    report: list[Metric] | None = None,
) -> Desire:
    """An explicit "no opinion" Desire: the runner still answers every tick (with the
    behaviour's ``report`` of this tick, if any)."""
    return Wish().to_desire(robot, name, tick, t, priority, state, epoch, report)


def metrics(report) -> list[Metric]:
    """A behaviour's ``report`` (name -> number) as wire ``Metric``s, in name order.

    Raises ``DecodeError`` (a ValueError) for what ``Desire`` would refuse: more than
    ``MAX_REPORT`` numbers, a bad name, a value that is not a finite number."""
    if not isinstance(report, dict):
        raise DecodeError(f"report: expected a dict of name -> number, got {type(report).__name__}")
    if len(report) > MAX_REPORT:
        raise DecodeError(f"report: {len(report)} numbers, at most {MAX_REPORT}")
    out = []
    for name in sorted(report, key=str):
        if not isinstance(name, str):
            raise DecodeError(f"report name {name!r}: expected a string")
        value = report[name]
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            value = float(value)  # numpy scalars too; the codec refuses the rest
        out.append(Metric(name=name, value=value))
    check_report(out)
    return out


class Behaviour(ABC):
    """Base class of every behaviour; see the module docstring for the lifecycle.

    Subclasses set ``name`` and ``priority`` as class defaults (overridable per instance with
    the ``name`` and ``priority`` keywords) and keep ``state`` current (their FSM state's
    name, shown on the dashboard) and may fill ``report`` each update with numbers they
    measured (name -> float, units in the name). ``required`` (default False): the robot stops
    while this behaviour is missing (see the module docstring).
    """

    name = "behaviour"
    priority = 50
    required = False

    def __init__(self, *, name: str | None = None, priority: int | None = None):
        if name is not None:
            self.name = name
        if priority is not None:
            self.priority = int(priority)
        self.info: RobotInfo | None = None
        self.state = "IDLE"
        self.report: dict[str, float] = {}  # this tick's numbers (see the module docstring)

    def setup(self, info: RobotInfo) -> None:
        """Called once with the robot's model before the first tick."""
        self.info = info

    def initialise(self) -> None:
        """Called before the first tick of each run (and after every reset); reset state here."""
        self.state = "IDLE"
        self.report = {}

    @abstractmethod
    def update(self, obs: Observation) -> Wish | None:
        """Decide for this tick: a Wish, or None for no opinion. Pure, never blocks."""

    def preempted(self, by: str) -> None:  # noqa: B027 (an optional hook)
        """Called before the next ``update`` when behaviour ``by`` took over the control this
        behaviour had while it still had an opinion (see ``PreemptWatch``); default no-op."""

    def terminate(self) -> None:  # noqa: B027 (an optional hook)
        """Called once at shutdown."""

    @property
    def radius(self) -> float:
        """The robot body radius, m (0.34 m PeopleBot before ``setup``)."""
        return self.info.radius if self.info is not None else 0.34


class PreemptWatch:
    """When behaviour ``name`` is pre-empted: the one rule of every launcher.

    A spell of control starts on a tick the arbiter's winner is ``name``. It ends on the first
    later tick with another winner: that is a pre-emption (``see`` returns the new winner's name,
    once) if ``name`` still had an opinion (``active``), and not one if it yielded (no opinion) or
    nobody won (``""``, e.g. a stop for a missing required behaviour). Pure, no I/O.
    """

    def __init__(self, name: str):
        self.name = name
        self.holding = False  # ``name`` won the last tick it was judged on

    def see(self, winner: str, active: bool) -> str | None:
        """One tick's arbiter verdict (``winner``; ``active``: ``name`` had an opinion); the
        pre-empting behaviour's name when ``preempted`` is due, else None."""
        if winner == self.name:
            self.holding = True
            return None
        was, self.holding = self.holding, False
        return winner if was and active and winner else None

    def reset(self) -> None:
        """A new run: no spell of control carries over."""
        self.holding = False


def registered() -> list[str]:
    """Names of every behaviour registered in the ``brooks.behaviours`` entry-point group."""
    return sorted({ep.name for ep in entry_points(group=GROUP)})


def load_behaviour(name: str) -> type[Behaviour]:
    """The Behaviour class registered as ``name``; KeyError lists the known names."""
    for ep in entry_points(group=GROUP):
        if ep.name == name:
            cls = ep.load()
            if not (isinstance(cls, type) and issubclass(cls, Behaviour)):
                raise TypeError(f"entry point {name!r} ({ep.value}) is not a Behaviour class")
            return cls
    raise KeyError(f"unknown behaviour {name!r}; registered: {', '.join(registered()) or 'none'}")


def behaviour_seed(run_seed: int, robot_index: int, slot: int) -> int:
    """The random seed of the ``slot``-th behaviour of robot ``robot_index`` in a run seeded
    ``run_seed``: the same in every launcher, so "seed 1" is one run in process and distributed."""
    return run_seed * 1000 + robot_index * 100 + slot


def parse_value(text: str):
    """A ``--param`` value: a Python literal (number, bool, string) or else the raw text."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return {"true": True, "false": False}.get(text.lower(), text)


def make_behaviour(
    impl: str,
    *,
    name: str | None = None,
    priority: int | None = None,
    params: dict | None = None,
    seed: int | None = None,
) -> Behaviour:
    """An instance of the registered behaviour ``impl`` with these constructor parameters; the
    ``seed`` goes to classes whose constructor takes one. KeyError for an unknown ``impl``,
    ValueError ("IMPL: bad parameters: ...") for parameters the class refuses."""
    cls = load_behaviour(impl)
    kwargs = dict(params or {})
    if seed is not None and "seed" in inspect.signature(cls.__init__).parameters:
        kwargs.setdefault("seed", seed)
    try:
        return cls(name=name or impl, priority=priority, **kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{impl}: bad parameters: {exc}") from None
