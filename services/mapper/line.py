"""A wall line kept as the moments of its points (ransac.py's lines): adding points or merging
two lines is O(1) in the points already held, and the total-least-squares fit (the principal
axis of the scatter) treats vertical walls as well as horizontal ones. Distances m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Line:
    """A wall line: moments of its inlier points, its TLS fit and its extent along the fit."""

    n: float = 0.0
    sx: float = 0.0
    sy: float = 0.0
    sxx: float = 0.0
    sxy: float = 0.0
    syy: float = 0.0
    cx: float = 0.0  # centroid, m
    cy: float = 0.0
    dx: float = 1.0  # unit direction
    dy: float = 0.0
    t0: float = 0.0  # extent along the direction from the centroid, m
    t1: float = 0.0
    checked: bool = False  # support checked since it last changed (support.py)

    @classmethod
    def from_points(cls, pts: np.ndarray) -> Line:
        """The line fitted to points (N, 2), m, spanning them."""
        line = cls()
        line.absorb(pts)
        return line

    def absorb(self, pts: np.ndarray) -> None:
        """Add points to the moments, refit, and stretch the extent to cover them."""
        ends = self.endpoints() if self.n else None
        self.checked = False
        x, y = pts[:, 0], pts[:, 1]
        self.n += len(pts)
        self.sx += float(x.sum())
        self.sy += float(y.sum())
        self.sxx += float((x * x).sum())  # not x @ x: BLAS threads stall on a loaded machine
        self.sxy += float((x * y).sum())
        self.syy += float((y * y).sum())
        self._fit()
        t = self.along(pts)
        lo, hi = float(t.min()), float(t.max())
        if ends is not None:
            te = self.along(ends.reshape(2, 2))
            lo, hi = min(lo, float(te.min())), max(hi, float(te.max()))
        self.t0, self.t1 = lo, hi

    def merge(self, other: Line) -> None:
        """Take over another line's points and extent."""
        ends = np.vstack((self.endpoints().reshape(2, 2), other.endpoints().reshape(2, 2)))
        self.checked = False
        for f in ("n", "sx", "sy", "sxx", "sxy", "syy"):
            setattr(self, f, getattr(self, f) + getattr(other, f))
        self._fit()
        t = self.along(ends)
        self.t0, self.t1 = float(t.min()), float(t.max())

    def _fit(self) -> None:
        n = self.n
        self.cx, self.cy = self.sx / n, self.sy / n
        cxx = self.sxx / n - self.cx * self.cx
        cxy = self.sxy / n - self.cx * self.cy
        cyy = self.syy / n - self.cy * self.cy
        a = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)  # principal axis of the scatter
        self.dx, self.dy = math.cos(a), math.sin(a)

    def along(self, pts: np.ndarray) -> np.ndarray:
        """Each point's (N, 2) position along the line from its centroid, m."""
        return (pts[:, 0] - self.cx) * self.dx + (pts[:, 1] - self.cy) * self.dy

    def endpoints(self) -> np.ndarray:
        """``[x1, y1, x2, y2]``, m."""
        return np.array(
            [
                self.cx + self.t0 * self.dx,
                self.cy + self.t0 * self.dy,
                self.cx + self.t1 * self.dx,
                self.cy + self.t1 * self.dy,
            ]
        )

    @property
    def length(self) -> float:
        """Extent along the line, m."""
        return self.t1 - self.t0
