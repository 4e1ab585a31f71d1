"""Commands, behaviour desires and the arbiter's account of who won."""

from __future__ import annotations

import math
import re
from dataclasses import field

from brooks.codec import MAX_NAME, DecodeError, message

ABSURD_VEL = 5.0  # m/s; a command beyond this is rejected, below it the robot's limits clamp it
ABSURD_ROT_VEL = 10.0  # rad/s
ABSURD_HEADING = 4 * math.pi  # rad
MAX_REPORT = 8
"""Most named numbers one behaviour may report per tick (``Desire.report``)."""
MAX_METRIC_NAME = 32
"""Longest name of a reported number, characters."""
METRIC_NAME = re.compile(r"[a-z][a-z0-9_]*")
"""A reported number's name: lower case letters, digits and ``_``, starting with a letter; by
convention it ends in its unit (``error_m``, ``nearest_m``, ``turn_rad``)."""


@message
class Command:
    """Motion command for one robot: velocity plus a heading change or a rotational velocity.

    ``tick`` is the sensor tick this command answers. Neither ``heading`` nor ``rot_vel`` set
    means no rotation.
    """

    robot: str
    tick: int
    t: float  # s
    v: float  # m/s, forward
    heading: float | None = None  # rad, change of heading relative to the current one
    rot_vel: float | None = None  # rad/s
    source: str = ""
    epoch: int = 0  # the run mark of the sensor tick it answers; another epoch's is ignored

    def validate(self):
        """Refuse heading with rot_vel, and speeds or turns beyond the ABSURD limits."""
        if self.heading is not None and self.rot_vel is not None:
            raise DecodeError("heading and rot_vel exclude each other")
        if abs(self.v) > ABSURD_VEL:
            raise DecodeError(f"v: {self.v} m/s is absurd (limit {ABSURD_VEL})")
        if self.rot_vel is not None and abs(self.rot_vel) > ABSURD_ROT_VEL:
            raise DecodeError(f"rot_vel: {self.rot_vel} rad/s is absurd")
        if self.heading is not None and abs(self.heading) > ABSURD_HEADING:
            raise DecodeError(f"heading: {self.heading} rad is absurd")


@message
class Channel:
    """One desired value with its strength in [0, 1] (ARIA's ArActionDesired channel)."""

    value: float
    strength: float = 1.0

    def validate(self):
        """Refuse a strength outside [0, 1]."""
        if not 0.0 <= self.strength <= 1.0:
            raise DecodeError(f"strength {self.strength} outside [0, 1]")


@message
class Metric:
    """One named number a behaviour reports with its desire (units in the name: ``error_m``)."""

    name: str
    value: float  # finite (the codec refuses NaN and infinities)

    def validate(self):
        """Refuse an empty, long or odd name (see ``METRIC_NAME``)."""
        if len(self.name) > MAX_METRIC_NAME or not METRIC_NAME.fullmatch(self.name):
            raise DecodeError(
                f"report name {self.name[:40]!r}: expected [a-z][a-z0-9_]*, at most "
                f"{MAX_METRIC_NAME} characters"
            )


def check_report(report: list[Metric]) -> None:
    """Refuse a report of more than ``MAX_REPORT`` numbers or with a name given twice."""
    if len(report) > MAX_REPORT:
        raise DecodeError(f"report: {len(report)} numbers, at most {MAX_REPORT}")
    if len({m.name for m in report}) != len(report):
        raise DecodeError("report: a name given twice")


def report_dict(report: list[Metric]) -> dict[str, float]:
    """A report as name -> value."""
    return {m.name: m.value for m in report}


@message
class Desire:
    """A behaviour's wish for one tick; every channel None means "no opinion".

    Units: vel m/s, heading rad (change), rot_vel rad/s, max_vel / max_neg_vel m/s,
    max_rot_vel rad/s. The limit channels combine by the most restrictive value.
    """

    robot: str
    name: str
    tick: int
    t: float
    priority: int
    state: str
    vel: Channel | None = None
    heading: Channel | None = None
    rot_vel: Channel | None = None
    max_vel: Channel | None = None
    max_neg_vel: Channel | None = None
    max_rot_vel: Channel | None = None
    epoch: int = 0  # the run mark of the sensor tick it answers
    report: list[Metric] = field(default_factory=list)  # what the behaviour measured this tick

    def validate(self):
        """Refuse long names or states, channels no Command could carry and a bad report."""
        if len(self.name) > MAX_NAME or len(self.state) > MAX_NAME:
            raise DecodeError(f"name or state longer than {MAX_NAME} characters")
        check_report(self.report)
        for name, limit in _CHANNEL_LIMITS:
            ch = getattr(self, name)
            if ch is not None and abs(ch.value) > limit:
                raise DecodeError(f"{name}: {ch.value} is absurd (limit {limit:g})")

    @property
    def has_opinion(self) -> bool:
        """Does any channel say something (all None: "no opinion")?"""
        return any(
            c is not None
            for c in (
                self.vel,
                self.heading,
                self.rot_vel,
                self.max_vel,
                self.max_neg_vel,
                self.max_rot_vel,
            )
        )


_CHANNEL_LIMITS = (
    ("vel", ABSURD_VEL),
    ("heading", ABSURD_HEADING),
    ("rot_vel", ABSURD_ROT_VEL),
    ("max_vel", ABSURD_VEL),
    ("max_neg_vel", ABSURD_VEL),
    ("max_rot_vel", ABSURD_ROT_VEL),
)
"""A desire's channel beyond these could only make an absurd command: refused as a Command is."""


@message
class BehaviourStatus:
    """The arbiter's view of one behaviour at one tick."""

    name: str
    priority: int
    state: str
    alive: bool
    answered: bool  # its desire for this tick arrived in time
    active: bool  # it had an opinion
    suppressed: bool  # it had an opinion but higher priorities left it no strength
    required: bool = False  # the robot stops while it is missing (``brooks arbiter --require``)
    report: list[Metric] = field(default_factory=list)  # its desire's report this tick, if any

    def validate(self):
        """Refuse a bad report (as ``Desire`` does)."""
        check_report(self.report)


@message
class ArbiterStatus:
    """Who won this tick and the command that resulted."""

    robot: str
    tick: int
    t: float
    winner: str  # highest-priority behaviour whose desire shaped the command, "" for none
    behaviours: list[BehaviourStatus]
    cmd: Command
    epoch: int = 0
    missing: list[str] = field(default_factory=list)  # required behaviours that did not answer:
    # while any is listed the command is a stop

    MAX_BYTES = 256 << 10
