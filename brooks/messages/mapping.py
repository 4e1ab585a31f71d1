"""What the mapper publishes: dead-reckoned pose, sonar map points and wall lines."""

from __future__ import annotations

from brooks.codec import DecodeError, message


@message
class Pose:
    """A dead-reckoned pose, m and rad, world frame."""

    robot: str
    tick: int
    t: float
    x: float
    y: float
    theta: float
    epoch: int = 0  # the simulator's run mark of the odometry it came from


@message
class MapPoints:
    """A batch of new map points, flat ``[x0, y0, x1, y1, ...]`` in m, world frame."""

    robot: str
    tick: int
    t: float
    seq: int  # batch number, from 0, so a receiver can see a gap
    xy: list[float]
    epoch: int = 0

    def validate(self):
        """Refuse an odd number of coordinates."""
        if len(self.xy) % 2:
            raise DecodeError("xy: odd number of coordinates")


@message
class MapLines:
    """All wall lines extracted so far, flat ``[x1, y1, x2, y2, ...]`` in m."""

    robot: str
    tick: int
    t: float
    lines: list[float]
    epoch: int = 0

    MAX_BYTES = 8 << 20

    def validate(self):
        """Refuse a list that is not whole lines (4 numbers each)."""
        if len(self.lines) % 4:
            raise DecodeError("lines: length is not a multiple of 4")


@message
class MapSnapshot:
    """The whole map so far, for late joiners: every point and line, plus the last batch seq."""

    robot: str
    tick: int
    seq: int
    xy: list[float]
    lines: list[float]
    epoch: int = 0

    MAX_BYTES = 8 << 20  # the transport's limit (brooks.bus.MAX_MESSAGE) less headroom

    def validate(self):
        """Refuse points or lines that are not whole (2 and 4 numbers each)."""
        if len(self.xy) % 2 or len(self.lines) % 4:
            raise DecodeError("xy or lines: wrong length")
