"""The learned map out to files: a MobileSim ``.map`` (lines in LINES, points in DATA, a RobotHome)
and a PNG drawn with Pillow (walls grey, points blue, lines red; y up, ``scale`` px per m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from brooks.mapfile import MapData, MapObject, format_map


def _rows(flat, width: int) -> list[tuple[float, ...]]:
    a = np.asarray(flat, dtype=float).reshape(-1, width)
    return [tuple(float(v) for v in row) for row in a]


def to_mapdata(
    xy, lines, home: tuple[float, float, float] | None = None, name: str = "learned"
) -> MapData:
    """A MapData from flat (or (N, 2) / (L, 4)) points and lines, m; ``home`` is x, y, theta."""
    data = MapData(name=name, lines=_rows(lines, 4), points=_rows(xy, 2))
    if home is not None:
        data.objects.append(MapObject("RobotHome", home[0], home[1], home[2], "Home"))
    return data


def save_map(data: MapData, path: str | Path) -> None:
    """Write ``.map`` text, or a PNG when ``path`` ends in ``.png``."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        render_png(data).save(path)
    else:
        path.write_text(format_map(data))


def save_snapshot(snap, path: str | Path, home: tuple[float, float, float] | None = None) -> None:
    """Write a ``MapSnapshot`` as ``.map`` or ``.png`` (by suffix)."""
    save_map(to_mapdata(snap.xy, snap.lines, home, name=Path(path).stem), path)


def render_png(
    data: MapData, scale: float = 50.0, margin: float = 0.5, walls=None, max_px: int = 4000
) -> Image.Image:
    """Draw a map: ``data.lines`` red, ``data.points`` blue, optional true ``walls`` grey (m).

    ``scale`` is pixels per metre (reduced so that neither side exceeds ``max_px``); y points up.
    """
    segs = np.asarray(data.lines, dtype=float).reshape(-1, 4)
    pts = np.asarray(data.points, dtype=float).reshape(-1, 2)
    truth = np.asarray(walls if walls is not None else [], dtype=float).reshape(-1, 4)
    xs = np.concatenate((segs[:, 0], segs[:, 2], pts[:, 0], truth[:, 0], truth[:, 2]))
    ys = np.concatenate((segs[:, 1], segs[:, 3], pts[:, 1], truth[:, 1], truth[:, 3]))
    if not len(xs):
        xs = ys = np.zeros(1)
    x0, y0 = xs.min() - margin, ys.min() - margin
    w_m, h_m = xs.max() + margin - x0, ys.max() + margin - y0
    scale = min(scale, max_px / max(w_m, h_m, 1e-6))
    size = (max(1, int(np.ceil(w_m * scale))), max(1, int(np.ceil(h_m * scale))))
    img = Image.new("RGB", size, "white")
    draw = ImageDraw.Draw(img)

    def px(x, y):
        return (x - x0) * scale, size[1] - 1 - (y - y0) * scale

    for x1, y1, x2, y2 in truth:
        draw.line([px(x1, y1), px(x2, y2)], fill=(170, 170, 170), width=3)
    for x, y in pts:
        cx, cy = px(x, y)
        draw.point((cx, cy), fill=(30, 60, 220))
    for x1, y1, x2, y2 in segs:
        draw.line([px(x1, y1), px(x2, y2)], fill=(220, 30, 30), width=2)
    home = next((o for o in data.objects if o.type == "RobotHome"), None)
    if home is not None:
        hx, hy = px(home.x, home.y)
        draw.ellipse([hx - 4, hy - 4, hx + 4, hy + 4], outline=(0, 150, 0), width=2)
    return img
