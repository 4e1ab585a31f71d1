"""Wall lines from sonar map points: seeded RANSAC, total-least-squares refit, gap splitting and
merging, incremental so that adding a batch of points is cheap.

``LineMap.add(xy)`` first gives each new point to an existing line it lies on (within ``tol`` of
the line and ``gap`` of its ends), which updates that line's moments and extent in O(1). Points
on no line wait in a pool; when ``trigger`` new ones (and at least ``grow`` times the pool) have
gathered, RANSAC runs on the pool only (the newest ``pool_max`` points; older unexplained points
stay in the map but stop being line candidates):
hypotheses through a random point and a random neighbour (within ``reach``) are scored on a
subsample, the best one's inliers are refit by total least squares (PCA, so vertical walls are
as good as horizontal ones), split where consecutive inliers are more than ``gap`` apart, and
each piece with ``min_points`` points and ``min_length`` length becomes a line. A line is
merged with an earlier one that is parallel (``merge_angle``), collinear (within ``2 tol``) and
overlapping or nearly touching (``gap``). A new piece must also hold ``min_density`` points per
metre and ``contrast`` times what the pool's points would put in its band if they were spread
evenly over their bounding box, and sparse tails are trimmed, so that scattered outliers do not
line up into walls. Hypotheses score as a ridge: points within ``tol`` minus half of those within
``2 tol``, so a chord through a smear scores low. Every line that appeared, grew or merged is then
checked against all the map's points (support.py: its longest run of bins dense and in contrast
with their flanks, refit to those points; ``local`` is that contrast, 0 turns the check off), at
the next extraction or when the lines are read. The lines handed out (``segments``) are turned
to the map's main directions, found from the lines themselves, and lines near no such direction
go (rectify.py, ``snap``); the lines kept inside are not changed by that. Every distance is m,
angles rad.
"""

from __future__ import annotations

import math

import numpy as np
from brooks.services.mapper.line import Line
from brooks.services.mapper.rectify import rectify
from brooks.services.mapper.support import (
    CellIndex,
    lines_through,
    supported_points,
    trim_sparse,
)

CHECK_EVERY = 10
"""Calls of ``add`` (sweeps, in the mapper) between support checks of the lines that grew; a
count of calls, not a clock or a read, so a lock-step run gives the same lines every time."""

REFITS = 2
"""Extra refits of a checked line to its supporting points (each re-selects them)."""

INDEX_LINES = 3
"""Lines to check at once from which the check buckets the points first (support.CellIndex)."""
REACH = 0.2
"""m, how far beyond a line's ends and sides (besides 4 ``tol``) its check looks: the bin."""


class LineMap:
    """All points seen so far and the wall lines extracted from them (see the module doc)."""

    def __init__(
        self,
        tol: float = 0.05,
        gap: float = 0.5,
        min_points: int = 12,
        min_length: float = 0.5,
        merge_angle: float = math.radians(5.0),
        reach: float = 1.0,
        hypotheses: int = 64,
        sample: int = 1500,
        min_density: float = 3.0,
        contrast: float = 3.0,
        trigger: int = 40,
        grow: float = 0.05,
        pool_max: int = 20000,
        seed: int = 0,
        local: float = 3.0,
        per_bin: float = 2.0,
        snap: float = math.radians(8.0),
    ):
        self.tol, self.gap, self.min_points, self.min_length = tol, gap, min_points, min_length
        self.merge_angle, self.reach = merge_angle, reach
        self.hypotheses, self.sample = hypotheses, sample
        self.trigger, self.min_density, self.contrast = trigger, min_density, contrast
        self.grow, self.pool_max, self.local, self.per_bin = grow, pool_max, local, per_bin
        self.snap = snap  # rad, rectify.py's snap to the main directions (0: off)
        self.rng = np.random.default_rng(seed)
        self.lines: list[Line] = []
        self._xy = np.empty((1024, 2))
        self._count = 0
        self._pool = np.empty((0, 2))
        self._fresh: list[np.ndarray] = []  # pool points not yet stacked onto _pool
        self._pool_new = 0
        self._box = None  # (min, max) corners of the pool in a RANSAC pass, m
        self._adds = 0  # calls of add (every CHECK_EVERY-th checks the lines that changed)

    @property
    def xy(self) -> np.ndarray:
        """Every point added so far, (N, 2) m."""
        return self._xy[: self._count]

    def segments(self) -> np.ndarray:
        """The lines as (L, 4) ``[x1, y1, x2, y2]`` rows, m: snapped to the map's main directions
        and without those that follow none (rectify.py), unless ``snap`` is 0."""
        if self.snap > 0:
            return rectify(self.lines, snap=self.snap, min_length=self.min_length)
        rows = [ln.endpoints() for ln in self.lines if ln.length >= self.min_length]
        return np.array(rows).reshape(-1, 4)

    def add(self, xy, extract: bool | None = None) -> bool:
        """Add points (N, 2) m; returns True when a line appeared, grew or merged.

        RANSAC over the pool runs when ``trigger`` new pool points have gathered, or always with
        ``extract=True`` (never with ``extract=False``).
        """
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        self._store(pts)
        changed = False
        if len(pts) and self.lines:
            pts, changed = self._assign(pts)
        if len(pts):
            self._fresh.append(pts)
            self._pool_new += len(pts)
        due = max(self.trigger, self.grow * len(self._pool))  # amortised O(1) per point
        run = self._pool_new >= due if extract is None else extract
        if run:
            pool = np.vstack((self._pool, *self._fresh))
            self._pool = pool if extract else pool[-self.pool_max :]  # full runs keep all
            self._fresh, self._pool_new = [], 0
            if len(self._pool) >= self.min_points:
                changed |= self._extract()
        self._adds += 1
        if self.local > 0 and (extract or self._adds % CHECK_EVERY == 0):
            for _ in range(3):  # a check can merge lines, and a merged line is checked again
                if all(ln.checked for ln in self.lines) or not self._check():
                    break
                changed = True
        return changed

    def _store(self, pts: np.ndarray) -> None:
        need = self._count + len(pts)
        if need > len(self._xy):
            grown = np.empty((max(need, 2 * len(self._xy)), 2))
            grown[: self._count] = self._xy[: self._count]
            self._xy = grown
        self._xy[self._count : need] = pts
        self._count = need

    def _arrays(self):
        c = np.array([(ln.cx, ln.cy) for ln in self.lines])
        d = np.array([(ln.dx, ln.dy) for ln in self.lines])
        t = np.array([(ln.t0, ln.t1) for ln in self.lines])
        return c, d, t

    def _assign(self, pts: np.ndarray) -> tuple[np.ndarray, bool]:
        """Give points to the nearest line they lie on; return the rest."""
        c, d, t = self._arrays()
        rel = pts[:, None, :] - c[None, :, :]  # (N, L, 2)
        along = (rel * d[None]).sum(axis=2)
        off = np.abs(rel[..., 0] * d[None, :, 1] - rel[..., 1] * d[None, :, 0])
        ok = (
            (off < self.tol)
            & (along > t[None, :, 0] - self.gap)
            & (along < t[None, :, 1] + self.gap)
        )
        off = np.where(ok, off, np.inf)
        best = off.argmin(axis=1)
        hit = np.isfinite(off[np.arange(len(pts)), best])
        touched = np.unique(best[hit])
        grown = []
        for k in touched:
            line = self.lines[k]
            before = line.length
            line.absorb(pts[hit & (best == k)])
            if line.length > before + 0.01:  # only a longer line can reach a new neighbour
                grown.append(line)
        self._merge_pass(grown)
        return pts[~hit], bool(len(touched))

    def _extract(self) -> bool:
        """RANSAC rounds over the pool until a few rounds find nothing, then the support check
        of every line that changed."""
        found = self._rounds()
        return (self.local > 0 and self._check()) or found

    def _check(self) -> bool:
        """Cut each changed line to the run its points support, refit (support.py); drop
        the unsupported. Returns True if any line changed."""
        changed, kept = False, []
        todo = sum(not ln.checked for ln in self.lines)
        cells = CellIndex(self.xy) if todo >= INDEX_LINES else None
        for ln in self.lines:
            if ln.checked:
                kept.append(ln)
                continue
            changed = True
            fit = self._supported(ln, cells)
            for _ in range(REFITS):  # refit to the ridge's own points until it settles
                if fit is None:
                    break
                again = self._supported(fit, cells)
                fit, settled = again, again is not None and again.n == fit.n
                if settled:
                    break
            if fit is not None:
                fit.checked = True
                kept.append(fit)
        self.lines = []
        for ln in kept:
            self.lines.append(ln)
            self._merge_pass([ln])
        return changed

    def _supported(self, ln: Line, cells: CellIndex | None = None) -> Line | None:
        """The line refit to the points that support it (support.py), or None; ``cells``
        narrows the search to the points near the line (the same result, faster)."""
        c, d = (ln.cx, ln.cy), (ln.dx, ln.dy)
        xy = self.xy if cells is None else cells.near(c, d, ln.t0, ln.t1, REACH + 4 * self.tol)
        pts = supported_points(
            xy,
            c,
            d,
            ln.t0,
            ln.t1,
            self.tol,
            per_bin=self.per_bin,
            contrast=self.local,
            min_length=self.min_length,
        )
        return Line.from_points(pts) if len(pts) >= self.min_points else None

    def _rounds(self) -> bool:
        """The RANSAC rounds of ``_extract``; True if they found a line."""
        found, failures = False, 0
        self._box = None  # the pool's bounding box, kept while no round takes a point on it
        while len(self._pool) >= self.min_points and failures < 3:
            new = self._round()
            if not new:
                failures += 1
                continue
            failures = 0
            found = True
            for line in new:
                self.lines.append(line)
                self._merge_pass([line])
        return found

    def _round(self) -> list[Line]:
        """One RANSAC hypothesis search on the pool; returns the accepted new lines."""
        pool, rng = self._pool, self.rng
        sub = (
            pool
            if len(pool) <= self.sample
            else pool[rng.choice(len(pool), self.sample, replace=False)]
        )
        h = self.hypotheses
        p = sub[rng.integers(len(sub), size=h)]
        dist = np.hypot(sub[None, :, 0] - p[:, None, 0], sub[None, :, 1] - p[:, None, 1])
        near = (dist > self.tol) & (dist < self.reach)
        pick = np.where(near, rng.random(near.shape), -1.0).argmax(axis=1)
        valid = near[np.arange(h), pick]
        if not valid.any():
            return []
        nrm, off = lines_through(p[valid], sub[pick[valid]])
        # a ridge, not a smear: count band - flank / 2 (products, not sub @ nrm.T: BLAS threads)
        dist = np.abs(sub[:, :1] * nrm[:, 0] + sub[:, 1:] * nrm[:, 1] - off[None, :])
        score = (dist < self.tol).sum(axis=0) - 0.5 * (dist < 2 * self.tol).sum(axis=0)
        k = int(score.argmax())
        inl = np.abs(pool[:, 0] * nrm[k, 0] + pool[:, 1] * nrm[k, 1] - off[k]) < self.tol
        if inl.sum() < self.min_points:
            return []
        fit = Line.from_points(pool[inl])  # refit, then take the refit line's inliers
        rel = pool - (fit.cx, fit.cy)
        inl = np.abs(rel[:, 0] * fit.dy - rel[:, 1] * fit.dx) < self.tol
        idx = np.flatnonzero(inl)
        t = fit.along(pool[idx])
        order = np.argsort(t)
        idx, t = idx[order], t[order]
        breaks = np.flatnonzero(np.diff(t) > self.gap) + 1
        if self._box is None:
            self._box = (pool.min(axis=0), pool.max(axis=0))
        span = self._box[1] - self._box[0]
        area = max(float(span[0]), 1.0) * max(float(span[1]), 1.0)  # m^2
        background = len(pool) / area * 2 * self.tol  # points per m of band
        density = max(self.min_density, self.contrast * background)
        taken = np.zeros(len(pool), dtype=bool)
        lines = []
        for piece, tp in zip(np.split(idx, breaks), np.split(t, breaks), strict=True):
            keep = trim_sparse(tp, density, self.min_points)
            length = float(tp[keep].max() - tp[keep].min()) if len(keep) else 0.0
            if (
                len(keep) >= self.min_points
                and length >= self.min_length
                and len(keep) >= density * length
            ):
                piece = piece[keep]
                lines.append(Line.from_points(pool[piece]))
                taken[piece] = True
        self._pool = pool[~taken]
        gone = pool[taken]
        if len(gone) and ((gone <= self._box[0]).any() or (gone >= self._box[1]).any()):
            self._box = None
        return lines

    def _merge_pass(self, changed: list[Line]) -> None:
        """Merge each changed line with any parallel, collinear, overlapping line."""
        todo = list(changed)
        while todo:
            a = todo.pop()
            if a not in self.lines:
                continue
            for b in self.lines:
                if b is not a and self._mergeable(a, b):
                    a.merge(b)
                    self.lines.remove(b)
                    todo.append(a)
                    break

    def _mergeable(self, a: Line, b: Line) -> bool:
        cos = abs(a.dx * b.dx + a.dy * b.dy)
        if cos < math.cos(self.merge_angle):
            return False
        eb = b.endpoints().reshape(2, 2)
        ea = a.endpoints().reshape(2, 2)
        rel_b = eb - (a.cx, a.cy)
        if np.abs(rel_b[:, 0] * a.dy - rel_b[:, 1] * a.dx).max() > self.tol:
            rel_a = ea - (b.cx, b.cy)
            if np.abs(rel_a[:, 0] * b.dy - rel_a[:, 1] * b.dx).max() > self.tol:
                return False
        tb = a.along(eb)
        return tb.max() >= a.t0 - self.gap and tb.min() <= a.t1 + self.gap


def extract_lines(xy, seed: int = 0, **params) -> np.ndarray:
    """All wall lines in one go: (L, 4) ``[x1, y1, x2, y2]`` rows, m."""
    lm = LineMap(seed=seed, **params)
    lm.add(xy, extract=True)
    return lm.segments()
