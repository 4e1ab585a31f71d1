"""Which part of a wall line the map's points really support (ransac.py's check of every line).

A wall seen by sonar is a thin ridge of points: many within ``tol`` of the line, few just beside
it. A chord that RANSAC drew through a smear of points (a corner seen through a 30 degree cone,
two walls a few centimetres apart after odometry drift, the points of a small block) has about
as many points beside it as on it, and a line that grew by absorbing points can reach past its
wall's end. So the line is cut into ``bin`` long bins along its direction and a bin is supported
when it holds at least ``per_bin`` points within ``tol`` and ``contrast`` times the density of
the flanks (``flank[0]`` to ``flank[1]`` tol on either side, scaled to the band's width); up to
``bridge`` sparse bins without a smear between supported ones count as supported. The line
keeps its longest run of supported bins (and the bin either side of it if that has points and
the contrast), refit (total least squares) to the band's points in that run; with fewer than
``min_points`` of them, or shorter than ``min_length``, it goes (ransac.py refits the new line
the same way until its points settle, at most ``REFITS`` times).
Distances m.
"""

from __future__ import annotations

import numpy as np


def longest_run(good: np.ndarray) -> tuple[int, int]:
    """(first index, length) of the longest run of True in ``good``; (0, 0) if none."""
    if not good.any():
        return 0, 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], good.astype(np.int8), [0]))))
    starts, ends = edges[::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k] - starts[k])


def bridged(good: np.ndarray, clean: np.ndarray, most: int) -> np.ndarray:
    """Bins in gaps of at most ``most`` bins between ``good`` ones, all of them ``clean``: a
    sparse stretch of a wall (fewer echoes there) is bridged, a smear is not."""
    out = np.zeros(len(good), dtype=bool)
    idx = np.flatnonzero(good)
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        if 1 < b - a <= most + 1 and clean[a + 1 : b].all():
            out[a + 1 : b] = True
    return out


def supported_points(
    xy: np.ndarray,
    c,
    d,
    t0: float,
    t1: float,
    tol: float,
    bin: float = 0.2,
    per_bin: float = 2.0,
    contrast: float = 3.0,
    flank: tuple[float, float] = (2.0, 4.0),
    min_length: float = 0.5,
    bridge: int = 2,
) -> np.ndarray:
    """The points (K, 2) of ``xy`` (N, 2) that support the line through ``c`` with unit
    direction ``d`` over ``[t0, t1]`` m from ``c`` (its longest supported run, module doc);
    empty when the run is shorter than ``min_length``."""
    rel = xy - np.asarray(c, dtype=float)
    t = rel[:, 0] * d[0] + rel[:, 1] * d[1]
    off = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
    lo = t0 - bin
    near = (off < flank[1] * tol) & (t >= lo) & (t < t1 + bin)
    t, off, pts = t[near], off[near], xy[near]
    nb = int((t1 + bin - lo) // bin) + 1
    b = ((t - lo) // bin).astype(int)
    band = np.bincount(b[off < tol], minlength=nb)
    side = np.bincount(b[off >= flank[0] * tol], minlength=nb) / (flank[1] - flank[0])
    clean = band >= contrast * side  # no smear here (an empty bin is clean)
    good = clean & (band >= per_bin)
    good |= bridged(good, clean, bridge)
    first, n = longest_run(good)
    if n * bin < min_length:
        return np.empty((0, 2))
    ridge = clean & (band >= 1)
    if first > 0 and ridge[first - 1]:  # a sparse end bin (a wall's last few points) still counts
        first, n = first - 1, n + 1
    if first + n < nb and ridge[first + n]:
        n += 1
    a = lo + first * bin
    keep = (off < tol) & (t >= a) & (t < a + n * bin)
    return pts[keep]


class CellIndex:
    """The points (N, 2) m bucketed in ``cell`` m squares, so that the points near one line are
    found without a pass over all of them (``supported_points`` of many lines)."""

    def __init__(self, xy: np.ndarray, cell: float = 0.5):
        self.xy, self.cell = xy, cell
        self.lo = xy.min(axis=0) if len(xy) else np.zeros(2)
        ij = ((xy - self.lo) // cell).astype(np.int64)
        self.ny = int(ij[:, 1].max()) + 1 if len(xy) else 1
        self.nx = int(ij[:, 0].max()) + 1 if len(xy) else 1
        key = ij[:, 0] * self.ny + ij[:, 1]
        self.order = np.argsort(key, kind="stable")
        self.bounds = np.searchsorted(key[self.order], np.arange(self.nx * self.ny + 1))

    def box(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        """The points within the box (and some beyond it), in their order in ``xy``."""
        i0, j0 = ((np.array([x0, y0]) - self.lo) // self.cell).astype(int)
        i1, j1 = ((np.array([x1, y1]) - self.lo) // self.cell).astype(int)
        i0, i1 = max(i0, 0), min(i1, self.nx - 1)
        j0, j1 = max(j0, 0), min(j1, self.ny - 1)
        if i0 > i1 or j0 > j1:
            return self.xy[:0]
        runs = [
            self.order[self.bounds[i * self.ny + j0] : self.bounds[i * self.ny + j1 + 1]]
            for i in range(i0, i1 + 1)
        ]
        return self.xy[np.sort(np.concatenate(runs))]

    def near(self, c, d, t0: float, t1: float, margin: float) -> np.ndarray:
        """The points (in ``xy``'s order) of the box around the line through ``c`` with unit
        direction ``d`` from ``t0`` to ``t1`` m, widened ``margin`` m every way."""
        xs = (c[0] + t0 * d[0], c[0] + t1 * d[0])
        ys = (c[1] + t0 * d[1], c[1] + t1 * d[1])
        m = margin + 1e-6
        return self.box(min(xs) - m, min(ys) - m, max(xs) + m, max(ys) + m)


def lines_through(p: np.ndarray, q: np.ndarray):
    """Unit normals (H, 2) and offsets (H,) of the lines through point pairs (H, 2)."""
    d = q - p
    norm = np.hypot(d[:, 0], d[:, 1])
    norm[norm == 0] = 1.0
    nrm = np.column_stack((-d[:, 1], d[:, 0])) / norm[:, None]
    return nrm, (nrm * p).sum(axis=1)


TRIM_WINDOW = 4
"""Points in the sliding window that decides whether a line's end is dense enough to keep."""


def trim_sparse(t: np.ndarray, density: float, min_points: int) -> np.ndarray:
    """Indices into sorted ``t`` (m) without the sparse tails: from the first to the last
    window of ``TRIM_WINDOW`` points dense to at least ``density`` per m (none if fewer than
    ``min_points``)."""
    m = TRIM_WINDOW
    if len(t) < max(m, min_points):
        return np.arange(0)
    span = t[m - 1 :] - t[: len(t) - m + 1]
    dense = np.flatnonzero(span * density <= m - 1)
    if not len(dense):
        return np.arange(0)
    return np.arange(dense[0], dense[-1] + m)
