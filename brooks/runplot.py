"""The figure of a run, in the seed report's style: a plan of the world with the robot's path.

``draw_run`` writes a PNG (matplotlib, off-screen): the true walls in black, the learned map's
points (small light purple dots) and lines (dark purple), each robot's true path coloured by the
behaviour that won each tick (ticks won by other than its most frequent winner also get a dot,
so a turn on the spot shows; the legend gives each one's share of the ticks drawn), its start
(green circle) and end (black square), and the point of least clearance (a red cross, labelled in
m).
Axes are in m, +y up, equal scale. ``brooks run`` draws ``OUT/run.png`` with it, and
``brooks map render A.map --over TRUE.map --trace trace.csv`` the same figure from files
(``read_trace`` reads the trace a run wrote; docs/scenarios.md gives its columns).
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from brooks.mapfile import MapData

COLOURS = {
    "avoid": "#d62728",
    "follow": "#1f77b4",
    "wander": "#2ca02c",
    "cruise": "#ff7f0e",
    "limiter": "#8c564b",
    "": "#7f7f7f",
}
"""Path colour per winning behaviour; "" is a tick nobody won (or with no status)."""
OTHERS = ("#17becf", "#bcbd22", "#e377c2", "#393b79", "#ad494a", "#637939")
"""Colours of behaviours not in ``COLOURS``, in order of first appearance."""
WALL, POINT, LINE = "black", "#c2a5cf", "#6a3d9a"
"""True walls, map points (light purple), map lines (dark purple): no path colour is purple."""
INCHES = 9.0
"""Longest side of the plot area, inches (at ``DPI``: 1350 px)."""
DPI = 150
JUMP_M = 0.5
"""m between a robot's consecutive ticks beyond which no path is drawn (a reset or teleport
moved it; driving moves it at most 0.075 m a tick)."""


class TraceError(ValueError):
    """A trace file that cannot be read: ``FILE:LINE: reason`` (``FILE: reason`` with no line)."""


def _float(text: str, source: str, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise TraceError(f"{source}:{line}: {column}: not a number: {text[:40]!r}") from None
    if not math.isfinite(value):
        raise TraceError(f"{source}:{line}: {column}: not finite: {text[:40]!r}")
    return value


def read_trace(path: str | Path) -> list[dict]:
    """The rows of a ``brooks run`` trace.csv as dicts: ``tick`` (int), ``robot``, ``x``, ``y``
    (m) and, where the file has them, ``clearance`` (m, None when empty) and ``winner``."""
    source = str(path)
    try:
        with open(path, newline="") as f:
            lines = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise TraceError(
            f"{source}: cannot read: {getattr(exc, 'strerror', None) or exc}"
        ) from None
    if not lines:
        raise TraceError(f"{source}:1: empty file (expected a header: tick,robot,x,y,...)")
    header = lines[0]
    lacking = [c for c in ("tick", "robot", "x", "y") if c not in header]
    if lacking:
        raise TraceError(f"{source}:1: header lacks column(s) {', '.join(lacking)}")
    rows = []
    for n, cells in enumerate(lines[1:], start=2):
        if len(cells) != len(header):
            raise TraceError(f"{source}:{n}: {len(cells)} cells, the header has {len(header)}")
        raw = dict(zip(header, cells, strict=True))
        try:
            tick = int(raw["tick"])
        except ValueError:
            raise TraceError(
                f"{source}:{n}: tick: not a whole number: {raw['tick'][:40]!r}"
            ) from None
        row = {"tick": tick, "robot": raw["robot"]}
        row["x"] = _float(raw["x"], source, n, "x")
        row["y"] = _float(raw["y"], source, n, "y")
        text = raw.get("clearance", "")
        row["clearance"] = _float(text, source, n, "clearance") if text else None
        row["winner"] = raw.get("winner", "")
        rows.append(row)
    return rows


def _pct(share: float) -> str:
    """A share as a percentage: whole from 10 %, one decimal below (0.2 %, not 0 %)."""
    return f"{share:.0%}" if share >= 0.1 else f"{share:.1%}"


def _colour(name: str, order: dict[str, str]) -> str:
    if name in COLOURS:
        return COLOURS[name]
    return order.setdefault(name, OTHERS[len(order) % len(OTHERS)])


def draw_run(
    path: str | Path, walls=(), rows=(), data: MapData | None = None, title: str = ""
) -> None:
    """Write the figure to ``path`` (PNG): ``walls`` the true walls (flat or (M, 4), m),
    ``rows`` trace rows (``tick``, ``robot``, ``x``, ``y``, optional ``winner`` and
    ``clearance``), ``data`` a learned map. The plot area's longer side is ``INCHES`` at
    ``DPI``; the legend stands to its right."""
    truth = np.asarray(walls, dtype=float).reshape(-1, 4)
    pts = np.asarray(data.points if data else [], dtype=float).reshape(-1, 2)
    segs = np.asarray(data.lines if data else [], dtype=float).reshape(-1, 4)
    rows = sorted(rows, key=lambda r: (r["robot"], r["tick"]))
    xy = np.array([(r["x"], r["y"]) for r in rows], dtype=float).reshape(-1, 2)
    xs = np.concatenate((truth[:, 0], truth[:, 2], segs[:, 0], segs[:, 2], pts[:, 0], xy[:, 0]))
    ys = np.concatenate((truth[:, 1], truth[:, 3], segs[:, 1], segs[:, 3], pts[:, 1], xy[:, 1]))
    if not len(xs):
        xs = ys = np.zeros(1)
    x0, x1, y0, y1 = xs.min() - 0.3, xs.max() + 0.3, ys.min() - 0.3, ys.max() + 0.3
    side = max(x1 - x0, y1 - y0, 1e-6)
    fig = Figure(figsize=(INCHES * (x1 - x0) / side, INCHES * (y1 - y0) / side))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    handles = []
    if len(truth):
        ax.add_collection(LineCollection(truth.reshape(-1, 2, 2), colors=WALL, linewidths=3.0))
        handles.append(Line2D([], [], color=WALL, lw=3.0, label=f"true walls ({len(truth)})"))
    if len(pts):
        ax.scatter(pts[:, 0], pts[:, 1], s=2, c=POINT, linewidths=0, zorder=2)
        handles.append(
            Line2D([], [], ls="", marker=".", color=POINT, label=f"map points ({len(pts)})")
        )
    if len(segs):
        ax.add_collection(LineCollection(segs.reshape(-1, 2, 2), colors=LINE, linewidths=1.4))
        handles.append(Line2D([], [], color=LINE, lw=1.4, label=f"map lines ({len(segs)})"))
    handles += _paths(ax, rows, xy)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3, alpha=0.5)
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    # no Software tag: the same run draws the same bytes whatever matplotlib's version
    fig.savefig(path, dpi=DPI, bbox_inches="tight", pad_inches=0.15, metadata={"Software": None})


def _paths(ax, rows: list[dict], xy: np.ndarray) -> list[Line2D]:
    """Each robot's path by winner, its start and end, and the least clearance; the handles."""
    if not rows:
        return []
    order: dict[str, str] = {}
    wins = Counter(r.get("winner") or "" for r in rows)
    robots = sorted({r["robot"] for r in rows})
    for robot in robots:
        idx = [i for i, r in enumerate(rows) if r["robot"] == robot]
        track = xy[idx]
        if len(track) > 1:
            colours = [_colour(rows[i].get("winner") or "", order) for i in idx[:-1]]
            seg = np.stack((track[:-1], track[1:]), axis=1)
            keep = np.hypot(*(track[1:] - track[:-1]).T) <= JUMP_M  # not across a reset
            colours = [c for c, k in zip(colours, keep, strict=True) if k]
            ax.add_collection(LineCollection(seg[keep], colors=colours, linewidths=2.0, zorder=3))
        main = Counter(rows[i].get("winner") or "" for i in idx).most_common(1)[0][0]
        rare = [i for i in idx if (rows[i].get("winner") or "") != main]  # a turn on the spot
        if rare:  # draws no line: mark each such tick
            c = [_colour(rows[i].get("winner") or "", order) for i in rare]
            ax.scatter(xy[rare, 0], xy[rare, 1], s=14, c=c, linewidths=0, zorder=4)
        ax.plot(*track[0], "o", ms=9, mfc="#2ca02c", mec="black", zorder=5)
        ax.plot(*track[-1], "s", ms=8, mfc="black", mec="white", zorder=5)
    handles = [
        Line2D(
            [], [], color=_colour(n, order), lw=3, label=f"{n or 'none'} won {_pct(c / len(rows))}"
        )
        for n, c in sorted(wins.items(), key=lambda kv: -kv[1])
    ]
    handles.append(
        Line2D([], [], ls="", marker="o", ms=8, mfc="#2ca02c", mec="black", label="start")
    )
    handles.append(Line2D([], [], ls="", marker="s", ms=7, mfc="black", label="end"))
    scored = [i for i, r in enumerate(rows) if r.get("clearance") is not None]
    if scored:
        i = min(scored, key=lambda i: (rows[i]["clearance"], rows[i]["tick"]))
        c = rows[i]["clearance"]
        ax.plot(*xy[i], "X", ms=12, mfc="#d62728", mec="white", zorder=6)
        ax.annotate(f"{c:.3f} m", xy[i], xytext=(8, 8), textcoords="offset points", fontsize=9)
        label = f"least clearance {c:.3f} m (tick {rows[i]['tick']})"
        handles.append(Line2D([], [], ls="", marker="X", ms=9, mfc="#d62728", label=label))
    return handles
