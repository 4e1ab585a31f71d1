"""A sonar-aware occupancy grid (Moravec and Elfes, 1985): cone sensor model, log-odds.

A Polaroid-style sonar reports the nearest echo anywhere in its ``cone`` wide beam, so a range D
says: every cell in the cone nearer than D is probably empty, and *some* cell on the arc at D is
occupied. Each beam adds ``l_free * w`` to its cone nearer than ``D - band`` and ``l_occ * w`` to
the cells its arc at D crosses, with ``w = 1 - (sin a / sin half)^2`` for a point ``a`` rad off
the axis (the beam is strongest on its axis). A reading with no echo (``>= max_range``) only marks
its cone free, up to ``noecho_free`` m (specular dropouts make "no echo" weak evidence). Arcs of
beams that see one wall from different places cross on the wall; free cones of other beams erase
the rest of each arc.

A beam is sampled in polar coordinates about a cell apart (a fixed template in the beam's frame,
nearest first, so a beam of range D is a prefix of it); each free sample stands for its share of
a cell's area, so a cell gets about ``l_free * w`` per beam wherever it is. All samples of a sweep
are summed with one ``np.bincount`` into the sweep's window, and only that window is clamped.
The grid grows when a beam leaves it, but never beyond ``bounds`` (the world's extent, set by
the mapper from WorldInfo) nor past ``max_cells`` cells: samples outside are dropped, so odd
odometry or a forged message cannot grow it without limit. ``refine`` puts an echo on the point
of its arc the grid believes most, which is where a map point belongs. Distances are m, angles
rad, log-odds in nats.
"""

from __future__ import annotations

import math

import numpy as np


def clean_ranges(ranges, max_range: float) -> np.ndarray:
    """Ranges (T,) m as floats: NaN or infinite reads as no echo, negative as 0."""
    d = np.asarray(ranges, dtype=float).ravel()
    return np.clip(np.where(np.isfinite(d), d, max_range), 0.0, None)


MAX_CELLS = 16_000_000
"""Cells the grid may hold (64 MB of float32): 200 m x 200 m at 0.05 m. Beyond, it stops growing."""


class OccupancyGrid:
    """Log-odds occupancy of square cells of ``res`` m; 0 = unknown, > 0 occupied."""

    def __init__(
        self,
        res: float = 0.05,
        cone: float = math.radians(30.0),
        l_occ: float = 0.6,
        l_free: float = -0.35,
        band: float | None = None,
        noecho_free: float = 1.5,
        clamp: float = 5.0,
        margin: float = 6.0,
        step: float = 1.0,
        bounds: tuple[tuple[float, float], tuple[float, float]] | None = None,
        max_cells: int = MAX_CELLS,
    ):
        if res <= 0 or cone <= 0 or cone >= math.pi:
            raise ValueError("grid: res > 0 and 0 < cone < pi")
        self.res, self.half = res, cone / 2.0
        self.l_occ, self.l_free, self.clamp = l_occ, l_free, clamp
        self.band = 0.75 * res if band is None else band
        self.noecho_free, self.margin, self.step = noecho_free, margin, step
        self.logodds = np.zeros((0, 0), dtype=np.float32)  # [iy, ix]
        self.x0 = self.y0 = 0.0  # m, corner of cell (0, 0)
        self.beams = 0
        self.bounds = bounds  # ((x_lo, y_lo), (x_hi, y_hi)) m, or None: unbounded
        self.max_cells = max_cells
        self.refused = 0  # times the grid would have grown past ``max_cells``
        self._tpl = None

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of cells: y then x."""
        return self.logodds.shape

    def update(self, origins, headings, ranges, max_range: float) -> None:
        """Add one sweep: transducer origins (T, 2) and headings (T,) in the world, ranges (T,)."""
        o = np.asarray(origins, dtype=float).reshape(-1, 2)
        h = np.asarray(headings, dtype=float).ravel()
        d = clean_ranges(ranges, max_range)
        if not len(d):
            return
        echo = d < max_range
        reach = np.where(echo, d + self.band, min(self.noecho_free, max_range))
        lo, hi = self._boxes(o, h, reach)
        self._cover(*self._clip(lo.min(axis=0), hi.max(axis=0)))
        ny, nx = self.shape
        if not nx:
            return
        # the sweep's window stays inside the grid; samples beyond it are dropped below
        top = (self.x0 + (nx - 0.5) * self.res, self.y0 + (ny - 0.5) * self.res)
        lo = np.clip(lo, (self.x0, self.y0), top)
        hi = np.clip(hi, (self.x0, self.y0), top)
        i0 = np.floor((lo - (self.x0, self.y0)) / self.res).astype(int)
        i1 = np.floor((hi - (self.x0, self.y0)) / self.res).astype(int)
        b0 = i0.min(axis=0)  # the window that holds every beam of the sweep
        bw, bh = int(i1[:, 0].max() - b0[0]) + 1, int(i1[:, 1].max() - b0[1]) + 1
        near = np.where(echo, np.maximum(d - self.band, 0.0), reach)
        f, v = self._samples(o, h, near, d[echo], echo, b0, bw, bh)
        add = np.bincount(f, v, minlength=bw * bh)
        win = self.logodds[b0[1] : b0[1] + bh, b0[0] : b0[0] + bw]
        np.clip(win + add.reshape(bh, bw), -self.clamp, self.clamp, out=win, casting="unsafe")
        self.beams += len(d)

    def _template(self, reach: float):
        """Free-space samples of one cone in its own frame, nearest first: radius m, cos and
        sin of the angle off the axis, and weight (angular weight times the share of a cell's
        area the sample stands for). Samples are ``step`` cells apart along and across."""
        if self._tpl is not None and self._tpl[0][-1] >= reach:
            return self._tpl
        dr = self.step * self.res
        radii = (np.arange(int(math.ceil(reach / dr)) + 1) + 0.5) * dr
        per = np.maximum(1, np.ceil(2 * self.half * radii / dr)).astype(int)
        r = np.repeat(radii, per)
        k = np.arange(len(r)) - np.repeat(np.cumsum(per) - per, per)
        da = 2 * self.half / np.repeat(per, per)
        a = -self.half + (k + 0.5) * da
        weight = (1.0 - (np.sin(a) / math.sin(self.half)) ** 2) * dr * r * da / self.res**2
        self._tpl = (r, np.cos(a), np.sin(a), weight)
        return self._tpl

    def _samples(self, o, h, near, d_echo, echo, b0, bw, bh):
        """Window cell indices and log-odds changes of a sweep, from polar samples: each beam's
        free cone (a prefix of the template, nearest first) and its occupied arc (a sample per
        cell). ``b0``, ``bw``, ``bh``: the window's first cell, width and height."""
        r, ca, sa, wt = self._template(float(near.max()))
        n = np.searchsorted(r, near)  # free samples of each beam
        beam = np.repeat(np.arange(len(near)), n)
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        c, s = np.cos(h), np.sin(h)
        rk = r[k]
        fx = o[beam, 0] + rk * (c[beam] * ca[k] - s[beam] * sa[k])
        fy = o[beam, 1] + rk * (s[beam] * ca[k] + c[beam] * sa[k])
        fv = self.l_free * wt[k]
        # the arc at each echo's range, about one sample per cell, one of them on the axis
        oe, he = o[echo], h[echo]
        m = 2 * np.ceil(self.half * d_echo / self.res).astype(int) + 1
        beam = np.repeat(np.arange(len(d_echo)), m)
        k = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
        a = -self.half + k * (2 * self.half / np.maximum(np.repeat(m, m) - 1, 1))
        ang = he[beam] + a
        ax = oe[beam, 0] + d_echo[beam] * np.cos(ang)
        ay = oe[beam, 1] + d_echo[beam] * np.sin(ang)
        av = self.l_occ * (1.0 - (np.sin(a) / math.sin(self.half)) ** 2)
        x, y = np.concatenate((fx, ax)), np.concatenate((fy, ay))
        ix = np.floor((x - self.x0) / self.res).astype(int) - b0[0]
        iy = np.floor((y - self.y0) / self.res).astype(int) - b0[1]
        ok = (ix >= 0) & (ix < bw) & (iy >= 0) & (iy < bh)  # all of them: cheap insurance
        return (iy * bw + ix)[ok], np.concatenate((fv, av))[ok]

    def at(self, xy) -> np.ndarray:
        """Log-odds at world points (N, 2), bilinear between cell centres; 0 outside the grid."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        fx = (xy[:, 0] - self.x0) / self.res - 0.5
        fy = (xy[:, 1] - self.y0) / self.res - 0.5
        ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
        ux, uy = fx - ix, fy - iy
        ny, nx = self.shape
        ok = (ix >= 0) & (ix < nx - 1) & (iy >= 0) & (iy < ny - 1)
        out = np.zeros(len(xy), dtype=float)
        g, i, j, u, v = self.logodds, iy[ok], ix[ok], ux[ok], uy[ok]
        out[ok] = (g[i, j] * (1 - u) + g[i, j + 1] * u) * (1 - v) + (
            g[i + 1, j] * (1 - u) + g[i + 1, j + 1] * u
        ) * v
        return out

    def refine(self, origins, headings, ranges, samples: int = 31):
        """Each echo moved to the most occupied point of its arc: (N, 2) points and their log-odds.

        The arc at range D across the cone is sampled at ``samples`` angles; ties go to the
        sample nearest the axis.
        """
        o = np.asarray(origins, dtype=float).reshape(-1, 2)
        h = np.asarray(headings, dtype=float).ravel()
        d = np.asarray(ranges, dtype=float).ravel()
        a = np.linspace(-self.half, self.half, samples)
        ang = h[:, None] + a[None, :]  # (N, S)
        px = o[:, 0, None] + d[:, None] * np.cos(ang)
        py = o[:, 1, None] + d[:, None] * np.sin(ang)
        lo = self.at(np.column_stack((px.ravel(), py.ravel()))).reshape(len(d), samples)
        best = (lo - 1e-6 * np.abs(a)[None, :]).argmax(axis=1)
        rows = np.arange(len(d))
        return np.column_stack((px[rows, best], py[rows, best])), lo[rows, best]

    def _boxes(self, o, h, reach):
        """Bounding boxes (T, 2) lo and hi of each beam's cone sector, padded by one cell."""
        angles = h[:, None] + np.array([-self.half, -self.half / 2, 0.0, self.half / 2, self.half])
        ex = o[:, 0, None] + reach[:, None] * np.cos(angles)
        ey = o[:, 1, None] + reach[:, None] * np.sin(angles)
        xs = np.column_stack((o[:, 0], ex))
        ys = np.column_stack((o[:, 1], ey))
        pad = self.res
        lo = np.column_stack((xs.min(axis=1), ys.min(axis=1))) - pad
        hi = np.column_stack((xs.max(axis=1), ys.max(axis=1))) + pad
        return lo, hi

    def _clip(self, lo, hi):
        """[lo, hi] cut to ``bounds`` (unchanged without bounds)."""
        if self.bounds is None:
            return lo, hi
        blo, bhi = self.bounds
        return np.clip(lo, blo, bhi), np.clip(hi, blo, bhi)

    def _cover(self, lo, hi) -> None:
        """Grow the grid (by ``margin`` m beyond the need, within ``bounds``) so that it holds
        [lo, hi]; a growth past ``max_cells`` is refused (counted in ``refused``)."""
        ny, nx = self.shape
        x1, y1 = self.x0 + nx * self.res, self.y0 + ny * self.res
        if nx and lo[0] >= self.x0 and lo[1] >= self.y0 and hi[0] < x1 and hi[1] < y1:
            return
        res, m = self.res, self.margin
        if nx:
            nlo = (min(lo[0] - m, self.x0), min(lo[1] - m, self.y0))
            nhi = (max(hi[0] + m, x1), max(hi[1] + m, y1))
        else:
            nlo, nhi = (lo[0] - m, lo[1] - m), (hi[0] + m, hi[1] + m)
        nlo, nhi = self._clip(np.asarray(nlo), np.asarray(nhi))
        nlo = (min(nlo[0], self.x0), min(nlo[1], self.y0)) if nx else nlo
        nhi = (max(nhi[0], x1), max(nhi[1], y1)) if nx else nhi
        sx = int(round((self.x0 - nlo[0]) / res)) if nx else 0
        sy = int(round((self.y0 - nlo[1]) / res)) if nx else 0
        x0 = self.x0 - sx * res if nx else nlo[0]
        y0 = self.y0 - sy * res if nx else nlo[1]
        nnx = int(math.ceil((nhi[0] - x0) / res)) + 1
        nny = int(math.ceil((nhi[1] - y0) / res)) + 1
        if nnx * nny > self.max_cells:
            self.refused += 1
            return
        grown = np.zeros((nny, nnx), dtype=np.float32)
        grown[sy : sy + ny, sx : sx + nx] = self.logodds
        self.logodds, self.x0, self.y0 = grown, x0, y0


class GridPoints:
    """Echoes through the grid: each sweep updates it, and an echo becomes a map point ``delay``
    sweeps later (once neighbouring views have added their evidence) at the most occupied point
    of its arc, if that point's log-odds is at least ``threshold``; otherwise it is rejected.
    """

    def __init__(
        self,
        sonar_x,
        sonar_y,
        sonar_heading,
        max_range: float,
        grid: OccupancyGrid | None = None,
        delay: int = 4,
        threshold: float = 2.0,
    ):
        self.ring = np.column_stack((sonar_x, sonar_y, sonar_heading)).astype(float)
        self.max_range = max_range
        self.grid = grid or OccupancyGrid()
        self.delay, self.threshold = delay, threshold
        self._pending: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.sweeps = 0
        self.accepted = 0
        self.rejected = 0

    def beams(self, pose):
        """World origins (T, 2) and headings (T,) of the transducers at robot ``pose``."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        sx, sy, hs = self.ring[:, 0], self.ring[:, 1], self.ring[:, 2]
        return np.column_stack((x + c * sx - s * sy, y + s * sx + c * sy)), hs + th

    def add(self, pose, ranges) -> tuple[np.ndarray, np.ndarray]:
        """Feed one sweep; return the points (N, 2) confirmed now and their transducers (N,)."""
        self.sweeps += 1
        d = clean_ranges(ranges, self.max_range)
        o, h = self.beams(pose)
        self.grid.update(o, h, d, self.max_range)
        idx = np.flatnonzero(d < self.max_range)
        self._pending.append((self.sweeps, idx, o[idx], h[idx], d[idx]))
        return self.flush(self.sweeps - self.delay)

    def flush(self, upto: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Judge the echoes of sweeps up to ``upto`` (all if None) against the grid as it is."""
        due = [p for p in self._pending if upto is None or p[0] <= upto]
        if not due:
            return np.empty((0, 2)), np.empty(0, dtype=int)
        self._pending = self._pending[len(due) :]
        idx = np.concatenate([p[1] for p in due])
        o = np.concatenate([p[2] for p in due])
        h = np.concatenate([p[3] for p in due])
        d = np.concatenate([p[4] for p in due])
        pts, lo = self.grid.refine(o, h, d)
        ok = lo >= self.threshold
        self.accepted += int(ok.sum())
        self.rejected += int((~ok).sum())
        return pts[ok], idx[ok]
