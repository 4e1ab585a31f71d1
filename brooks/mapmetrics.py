"""How good a learned map is against the true walls (numpy-vectorised).

- ``map_point_err_*``: distance, m, from each map point to the nearest true wall segment.
- ``map_line_coverage``: share of true wall length lying within ``dist`` m of an extracted line
  that is within ``angle`` rad of parallel to it.
- ``map_line_false_frac``: share of extracted line length that matches no true wall the same way.
- ``map_wall_seen_frac``: share of true wall length the map's points reach at all (``SEEN`` points
  within ``dist`` m of the wall and of the spot along it): what the robot's path showed the
  sonar, so an upper bound of the coverage any line extraction of these points can reach.
- ``map_line_coverage_seen``: coverage of that seen wall length alone (extraction, not
  exploration).

Lengths are measured by sampling every segment each ``step`` m.
"""

from __future__ import annotations

import math

import numpy as np

DIST = 0.1  # m
ANGLE = math.radians(5.0)  # rad
STEP = 0.02  # m
SEEN = 3  # map points near a stretch of wall that make it "seen"


def _segments(a) -> np.ndarray:
    return np.asarray(a, dtype=float).reshape(-1, 4)


def point_segment_distance(xy, segs, chunk: int = 20000) -> np.ndarray:
    """Distance (N,) m from each point (N, 2) to the nearest segment (M, 4); inf if M == 0."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    segs = _segments(segs)
    if not len(segs):
        return np.full(len(pts), np.inf)
    a, b = segs[:, :2], segs[:, 2:]
    ab = b - a
    ll = (ab * ab).sum(axis=1)
    ll[ll == 0] = 1e-12
    out = np.empty(len(pts))
    for s in range(0, len(pts), chunk):
        p = pts[s : s + chunk, None, :]  # (n, 1, 2)
        u = np.clip(((p - a) * ab).sum(axis=2) / ll, 0.0, 1.0)
        q = a + u[..., None] * ab
        out[s : s + chunk] = np.sqrt(((p - q) ** 2).sum(axis=2)).min(axis=1)
    return out


def _nearest(pts: np.ndarray, segs: np.ndarray, chunk: int = 20000):
    """Each point's nearest segment (N,), its distance (N,) m and position along it (N,) m."""
    a, ab = segs[:, :2], segs[:, 2:] - segs[:, :2]
    ll = np.maximum((ab * ab).sum(axis=1), 1e-12)
    k, d, s = (np.empty(len(pts), dtype=int), np.empty(len(pts)), np.empty(len(pts)))
    for c in range(0, len(pts), chunk):
        p = pts[c : c + chunk, None, :]
        u = np.clip(((p - a) * ab).sum(axis=2) / ll, 0.0, 1.0)
        dist = np.sqrt(((p - (a + u[..., None] * ab)) ** 2).sum(axis=2))
        best = dist.argmin(axis=1)
        rows = np.arange(len(best))
        k[c : c + chunk], d[c : c + chunk] = best, dist[rows, best]
        s[c : c + chunk] = u[rows, best] * np.sqrt(ll[best])
    return k, d, s


def seen_samples(xy, walls, dist: float = DIST, step: float = STEP, seen: int = SEEN):
    """Samples along ``walls`` (M, 4) every ``step`` m: a mask of those with at least ``seen``
    of the points ``xy`` (N, 2) within ``dist`` m of the wall and of the sample along it, the
    samples' wall index and their length (the order of ``_samples``)."""
    pts, seg, w = _samples(walls, step)
    mask = np.zeros(len(pts), dtype=bool)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if not len(xy) or not len(walls):
        return mask, seg, w
    k, d, s = _nearest(xy, walls)
    near = d <= dist
    start = walls[seg, :2]
    along = np.hypot(pts[:, 0] - start[:, 0], pts[:, 1] - start[:, 1])
    for j in np.unique(seg):
        sj = np.sort(s[near & (k == j)])
        rows = np.flatnonzero(seg == j)
        lo = np.searchsorted(sj, along[rows] - dist)
        hi = np.searchsorted(sj, along[rows] + dist, side="right")
        mask[rows] = hi - lo >= seen
    return mask, seg, w


def _samples(segs: np.ndarray, step: float):
    """Points along each segment (one per ``step``), their segment index and their length, m."""
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    counts = np.maximum(1, np.ceil(lengths / step).astype(int))
    seg = np.repeat(np.arange(len(segs)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    u = (np.arange(len(seg)) - first + 0.5) / counts[seg]
    pts = segs[seg, :2] + u[:, None] * (segs[seg, 2:] - segs[seg, :2])
    return pts, seg, (lengths / counts)[seg]


def _matched(src: np.ndarray, ref: np.ndarray, dist: float, angle: float, step: float):
    """Samples of ``src`` (``_samples``): whether each lies within dist and angle of some
    ``ref`` segment, and each one's length."""
    pts, seg, w = _samples(src, step)
    if not len(ref):
        return np.zeros(len(pts), dtype=bool), w
    ds = src[:, 2:] - src[:, :2]
    dr = ref[:, 2:] - ref[:, :2]
    ns = np.hypot(ds[:, 0], ds[:, 1])
    nr = np.hypot(dr[:, 0], dr[:, 1])
    cos = np.abs(ds @ dr.T) / np.maximum(ns[:, None] * nr[None, :], 1e-12)  # (S, R)
    parallel = cos >= math.cos(angle)
    a, ab = ref[:, :2], dr
    ll = np.maximum((ab * ab).sum(axis=1), 1e-12)
    matched = np.zeros(len(pts), dtype=bool)
    for s in range(0, len(pts), 20000):
        p = pts[s : s + 20000, None, :]
        u = np.clip(((p - a) * ab).sum(axis=2) / ll, 0.0, 1.0)
        d = np.sqrt(((p - (a + u[..., None] * ab)) ** 2).sum(axis=2))  # (n, R)
        matched[s : s + 20000] = ((d <= dist) & parallel[seg[s : s + 20000]]).any(axis=1)
    return matched, w


def _matched_length(
    src: np.ndarray, ref: np.ndarray, dist: float, angle: float, step: float
) -> tuple[float, float]:
    """(length of ``src`` within dist and angle of some ``ref`` segment, total src length)."""
    if not len(src):
        return 0.0, 0.0
    matched, w = _matched(src, ref, dist, angle, step)
    return float(w[matched].sum()), float(w.sum())


def map_metrics(
    xy, lines, walls, dist: float = DIST, angle: float = ANGLE, step: float = STEP
) -> dict:
    """Point error and line coverage figures of a learned map against the true walls.

    ``xy`` flat or (N, 2) points, ``lines`` and ``walls`` flat or (M, 4) segments, all m.
    """
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    lines, walls = _segments(lines), _segments(walls)
    err = point_segment_distance(pts, walls)
    if len(walls):
        hit, w = _matched(walls, lines, dist, angle, step)
        seen = seen_samples(pts, walls, dist, step)[0]
    else:
        hit = seen = w = np.zeros(0)
    covered, wall_len, seen_len = float(w[hit].sum()), float(w.sum()), float(w[seen].sum())
    good, line_len = _matched_length(lines, walls, dist, angle, step)
    return {
        "map_points": int(len(pts)),
        "map_point_err_median_m": float(np.median(err)) if len(pts) else float("nan"),
        "map_point_err_p95_m": float(np.percentile(err, 95)) if len(pts) else float("nan"),
        "map_lines": int(len(lines)),
        "map_line_coverage": covered / wall_len if wall_len else 0.0,
        "map_line_false_frac": (line_len - good) / line_len if line_len else 0.0,
        "map_wall_seen_frac": seen_len / wall_len if wall_len else 0.0,
        "map_line_coverage_seen": float(w[hit & seen].sum()) / seen_len if seen_len else 0.0,
    }
