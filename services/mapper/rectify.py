"""Wall directions from the map's own lines: snap each line to the building's main directions and
drop the lines that follow none of them (ransac.py's ``LineMap.segments``).

Buildings are built along a few directions (most along two at right angles). A true wall line
fitted to sonar points is off its direction by a few degrees where the cone's smear lies on one
side of it; a chord RANSAC found through the smear at a corner or a notch runs at an angle no
wall of the building has. The main directions are found from the lines themselves, with no
frame assumed: a histogram of line directions (mod pi) weighted by length, whose peaks holding
at least ``share`` of the total length, or two parallel lines of at least ``pair`` m that lie at
least ``pair`` m apart (two walls, as an octagon's opposite faces, not one corner's chord), are
the directions (at most ``most``, each the length-weighted mean of its lines within
``apart / 2``, found greedily, ``apart`` rad from the others). A line within ``snap`` rad of a
direction is turned to it about its points' centroid; a line near none is dropped unless it is
``keep_long`` m or longer (a wall of its own direction). With fewer than ``min_total`` m of lines
nothing is known yet and the lines are returned as they are. Distances m, angles rad.
"""

from __future__ import annotations

import math

import numpy as np


def _parallel_walls(sel: np.ndarray, a: float, centres, weights, pair: float) -> bool:
    """Whether two of the lines ``sel`` (a mask), at least ``pair`` m long, lie at least ``pair``
    m apart across direction ``a`` (rad): two walls of one direction, not one chord."""
    idx = np.flatnonzero(sel & (weights >= pair))
    if len(idx) < 2:
        return False
    off = centres[idx] @ (-math.sin(a), math.cos(a))
    return float(off.max() - off.min()) >= pair


def directions(
    angles: np.ndarray,
    weights: np.ndarray,
    share: float = 0.1,
    apart: float = math.radians(15.0),
    most: int = 8,
    centres=None,
    pair: float = 1.0,
) -> list[float]:
    """The main directions (rad, mod pi) of lines at ``angles`` (rad) weighted by length
    ``weights`` (m): those holding ``share`` of the length, or (given the lines' ``centres``,
    (L, 2) m) two parallel walls (``_parallel_walls``)."""
    a = np.mod(np.asarray(angles, dtype=float), math.pi)
    w = np.asarray(weights, dtype=float).copy()
    length = w.copy()
    total = float(w.sum())
    out: list[float] = []
    while total > 0 and len(out) < most:
        # the weight within apart / 2 of each line's own direction; the heaviest is the peak
        diff = np.abs((a[:, None] - a[None, :] + math.pi / 2) % math.pi - math.pi / 2)
        near = diff < apart / 2
        mass = (near * w[None, :]).sum(axis=1)
        k = int(mass.argmax())
        if mass[k] <= 0:
            break
        if mass[k] < share * total and not (
            centres is not None and _parallel_walls(near[k] & (w > 0), a[k], centres, length, pair)
        ):
            w[near[k]] = 0.0  # too little: not a direction, but a lighter peak may still be one
            continue
        ref = a[k]
        for width in (apart / 2,):  # the peak's weighted mean
            dev = (a - ref + math.pi / 2) % math.pi - math.pi / 2
            sel = (np.abs(dev) < width) & (w > 0)
            if not sel.any():
                break
            ref = float((ref + np.average(dev[sel], weights=w[sel])) % math.pi)
        out.append(ref)
        w[np.abs((a - out[-1] + math.pi / 2) % math.pi - math.pi / 2) < apart] = 0.0
    return out


def rectify(
    lines,
    snap: float = math.radians(8.0),
    share: float = 0.1,
    keep_long: float = 2.5,
    min_total: float = 5.0,
    min_length: float = 0.5,
) -> np.ndarray:
    """(L, 4) ``[x1, y1, x2, y2]`` rows, m, of ``lines`` (ransac.py ``Line``) snapped to the
    map's main directions, without those near none (module doc)."""
    lines = [ln for ln in lines if ln.length >= min_length]
    if not lines:
        return np.empty((0, 4))
    ang = np.array([math.atan2(ln.dy, ln.dx) for ln in lines])
    length = np.array([ln.length for ln in lines])
    if length.sum() < min_total:
        return np.array([ln.endpoints() for ln in lines]).reshape(-1, 4)
    centres = np.array([(ln.cx, ln.cy) for ln in lines])
    main = directions(ang, length, share, centres=centres)
    rows = []
    for ln, a, L in zip(lines, ang, length, strict=True):
        dev = [abs((a - m + math.pi / 2) % math.pi - math.pi / 2) for m in main]
        k = int(np.argmin(dev)) if dev else -1
        if k < 0 or dev[k] > snap:
            if L >= keep_long:
                rows.append(ln.endpoints())
            continue
        m = main[k]
        dx, dy = math.cos(m), math.sin(m)
        ends = ln.endpoints().reshape(2, 2) - (ln.cx, ln.cy)
        t = ends @ (dx, dy)
        rows.append([ln.cx + t[0] * dx, ln.cy + t[0] * dy, ln.cx + t[1] * dx, ln.cy + t[1] * dy])
    return np.array(rows, dtype=float).reshape(-1, 4)
