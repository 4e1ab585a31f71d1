"""A sonar-aware occupancy grid (Moravec and Elfes, 1985): cone sensor model, log-odds.

A Polaroid-style sonar reports the nearest echo anywhere in its ``cone`` wide beam, so a range D
says: every cell in the cone nearer than D is probably empty, and *some* cell on the arc at D is
occupied. Each beam adds ``l_free * w`` to the cells of its cone nearer than ``D - band`` and
``l_occ * w`` to the cells of the arc ``|r - D| <= band``, with ``w = 1 - (a / half)^2`` for a
cell ``a`` rad off the axis (the beam is strongest on its axis). A reading with no echo
(``>= max_range``) only marks its cone free, up to ``noecho_free`` m (specular dropouts make "no
echo" weak evidence, so it is short). Arcs of beams that see one wall from different places cross
on the wall; free cones of other beams erase the rest of each arc.

Each beam touches only the cells of its cone's bounding box; all beams of a sweep are done at once
(padded to the largest box) and summed with ``np.bincount``. The grid grows when a beam leaves
it. ``refine`` puts an echo on the cell of its arc the grid believes most, which is where a map
point belongs. Distances are m, angles rad, log-odds in nats.
"""

from __future__ import annotations

import math

import numpy as np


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
        group: int = 8,
    ):
        if res <= 0 or cone <= 0 or cone >= math.pi:
            raise ValueError("grid: res > 0 and 0 < cone < pi")
        self.res, self.half = res, cone / 2.0
        self.l_occ, self.l_free, self.clamp = l_occ, l_free, clamp
        self.band = 0.75 * res if band is None else band
        self.noecho_free, self.margin, self.group = noecho_free, margin, group
        self.logodds = np.zeros((0, 0), dtype=np.float32)  # [iy, ix]
        self.x0 = self.y0 = 0.0  # m, corner of cell (0, 0)
        self.beams = 0

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    def update(self, origins, headings, ranges, max_range: float) -> None:
        """Add one sweep: transducer origins (T, 2) and headings (T,) in the world, ranges (T,)."""
        o = np.asarray(origins, dtype=float).reshape(-1, 2)
        h = np.asarray(headings, dtype=float).ravel()
        d = np.asarray(ranges, dtype=float).ravel()
        if not len(d):
            return
        echo = d < max_range
        reach = np.where(echo, d + self.band, min(self.noecho_free, max_range))
        lo, hi = self._boxes(o, h, reach)
        self._cover(lo.min(axis=0), hi.max(axis=0))
        i0 = np.floor((lo - (self.x0, self.y0)) / self.res).astype(int)
        i1 = np.floor((hi - (self.x0, self.y0)) / self.res).astype(int)
        b0 = i0.min(axis=0)  # the window that holds every beam of the sweep
        bw, bh = int(i1[:, 0].max() - b0[0]) + 1, int(i1[:, 1].max() - b0[1]) + 1
        near = np.where(echo, np.maximum(d - self.band, 0.0), reach)
        far = np.where(echo, d + self.band, 0.0)
        # beams in groups of similar box size, so that little is padded
        order = np.argsort((i1 - i0).prod(axis=1))
        flats, deltas = [], []
        for k in np.array_split(order, max(1, len(order) // self.group)):
            f, v = self._beams(o[k], h[k], near[k], far[k], i0[k], i1[k], b0, bw)
            flats.append(f)
            deltas.append(v)
        add = np.bincount(np.concatenate(flats), np.concatenate(deltas), minlength=bw * bh)
        win = self.logodds[b0[1] : b0[1] + bh, b0[0] : b0[0] + bw]
        np.clip(win + add.reshape(bh, bw), -self.clamp, self.clamp, out=win, casting="unsafe")
        self.beams += len(d)

    def _beams(self, o, h, near, far, i0, i1, b0, bw):
        """Window cell indices and log-odds changes of some beams: free nearer than ``near``,
        occupied out to ``far`` (m), weighted by the angle off each axis."""
        res, f32 = self.res, np.float32
        w, hgt = int((i1[:, 0] - i0[:, 0]).max()) + 1, int((i1[:, 1] - i0[:, 1]).max()) + 1
        ax = np.arange(w, dtype=f32)[None, None, :]
        ay = np.arange(hgt, dtype=f32)[None, :, None]
        # cell centres relative to each transducer, (B, 1, W) and (B, H, 1), m
        rx = (self.x0 + (i0[:, 0] + 0.5) * res - o[:, 0]).astype(f32)[:, None, None] + ax * res
        ry = (self.y0 + (i0[:, 1] + 0.5) * res - o[:, 1]).astype(f32)[:, None, None] + ay * res
        c, s = np.cos(h).astype(f32)[:, None, None], np.sin(h).astype(f32)[:, None, None]
        r2 = rx * rx + ry * ry  # (B, H, W), m^2
        cross = ry * c - rx * s  # r sin(off)
        # angular weight 1 - (sin(off) / sin(half))^2, in front of the transducer only
        weight = 1.0 - cross * cross / (r2 * f32(math.sin(self.half) ** 2) + f32(1e-12))
        near2 = (near * near).astype(f32)[:, None, None]
        far2 = (far * far).astype(f32)[:, None, None]
        touched = (weight > 0.0) & (rx * c + ry * s > 0.0) & (r2 <= np.maximum(near2, far2))
        touched &= (ax <= (i1[:, 0] - i0[:, 0])[:, None, None]) & (
            ay <= (i1[:, 1] - i0[:, 1])[:, None, None]
        )
        value = np.where(r2 < near2, f32(self.l_free), f32(self.l_occ)) * weight
        lx = (i0[:, 0] - b0[0])[:, None, None] + np.arange(w)[None, None, :]
        ly = (i0[:, 1] - b0[1])[:, None, None] + np.arange(hgt)[None, :, None]
        return (ly * bw + lx)[touched], value[touched]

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

    def occupied(self, threshold: float = 1.0) -> np.ndarray:
        """Centres (N, 2) of the cells with log-odds above ``threshold``."""
        iy, ix = np.nonzero(self.logodds > threshold)
        return np.column_stack((self.x0 + (ix + 0.5) * self.res, self.y0 + (iy + 0.5) * self.res))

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

    def _cover(self, lo, hi) -> None:
        """Grow the grid (by ``margin`` m beyond the need) so that it holds [lo, hi]."""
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
        sx = int(round((self.x0 - nlo[0]) / res)) if nx else 0
        sy = int(round((self.y0 - nlo[1]) / res)) if nx else 0
        x0 = self.x0 - sx * res if nx else nlo[0]
        y0 = self.y0 - sy * res if nx else nlo[1]
        nnx = int(math.ceil((nhi[0] - x0) / res)) + 1
        nny = int(math.ceil((nhi[1] - y0) / res)) + 1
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
        d = np.asarray(ranges, dtype=float)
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
