"""The one map picture: a ``MapData`` drawn as PNG bytes with Pillow (docs/maps.md).

``scale`` is pixels per metre, +y points up (row 0 is the top of the map), and ``margin`` m of
white surrounds everything drawn. Neither side exceeds ``MAX_PX``: a larger map is drawn at a
smaller scale, never cropped. ``min_width_px`` raises the scale so the picture is at least that
wide (the dashboard's saved PNG: ``DASHBOARD_WIDTH_PX``), the cap still winning; lines, dots and
the ring grow with the scale above ``SCALE`` (keeping their width in m), so they stay clear.
Colours, in drawing order: true walls (when given) light grey under everything, map points black
3 x 3 px dots, map lines red, the RobotHome a green ring.

Flat lists (a ``MapSnapshot``'s ``xy`` and ``lines``) go through ``brooks.mapfile.from_flat``.
"""

from __future__ import annotations

import io
import math

import numpy as np
from PIL import Image, ImageDraw

from brooks.mapfile import MapData

SCALE = 50.0
"""px per m unless told otherwise."""
MARGIN = 0.5
"""m of white around the drawing."""
MAX_PX = 4000
"""Longest side of the picture, px; a larger map is drawn at a smaller scale."""
DASHBOARD_WIDTH_PX = 1600
"""Least width of the dashboard's saved PNG, px (viewer/panel.py ``map_download``)."""

BACKGROUND = (255, 255, 255)
WALL = (170, 170, 170)
"""True walls (the simulator's world), 3 px wide, under the map."""
POINT = (0, 0, 0)
"""Map points, 3 x 3 px."""
LINE = (220, 30, 30)
"""Map lines (the mapper's RANSAC walls), 2 px wide."""
HOME = (0, 150, 0)
"""The first RobotHome object: a ring of 4 px radius."""


def render_png(
    data: MapData,
    walls=(),
    scale: float = SCALE,
    margin: float = MARGIN,
    max_px: int = MAX_PX,
    min_width_px: int = 0,
) -> bytes:
    """PNG bytes of ``data`` (lines, points, RobotHome) over optional true ``walls`` (flat or
    (M, 4) segments, m); ``scale`` px per m, raised to make the picture ``min_width_px`` wide,
    then reduced so neither side exceeds ``max_px``."""
    if not (math.isfinite(scale) and scale > 0 and max_px >= 1 and min_width_px >= 0):
        raise ValueError(
            f"scale {scale!r} px/m and max_px {max_px!r} must be positive, "
            f"min_width_px {min_width_px!r} not negative"
        )
    segs = np.asarray(data.lines, dtype=float).reshape(-1, 4)
    pts = np.asarray(data.points, dtype=float).reshape(-1, 2)
    truth = np.asarray(walls, dtype=float).reshape(-1, 4)
    xs = np.concatenate((segs[:, 0], segs[:, 2], pts[:, 0], truth[:, 0], truth[:, 2]))
    ys = np.concatenate((segs[:, 1], segs[:, 3], pts[:, 1], truth[:, 1], truth[:, 3]))
    if not len(xs):
        xs = ys = np.zeros(1)
    x0, y0 = xs.min() - margin, ys.min() - margin
    w_m, h_m = xs.max() + margin - x0, ys.max() + margin - y0
    scale = max(scale, min_width_px / max(w_m, 1e-6))
    scale = min(scale, max_px / max(w_m, h_m, 1e-6))
    grow = max(1.0, scale / SCALE)  # strokes keep their width in m on a finer picture
    wall_w, line_w, dot, ring = round(3 * grow), round(2 * grow), round(grow), round(4 * grow)
    size = (
        min(max_px, max(1, math.ceil(w_m * scale))),
        min(max_px, max(1, math.ceil(h_m * scale))),
    )
    img = Image.new("RGB", size, BACKGROUND)
    draw = ImageDraw.Draw(img)

    def px(x: float, y: float) -> tuple[float, float]:
        return (x - x0) * scale, size[1] - 1 - (y - y0) * scale

    for x1, y1, x2, y2 in truth:
        draw.line([px(x1, y1), px(x2, y2)], fill=WALL, width=wall_w)
    if len(pts):  # a 3 x 3 dot (more when grown), painted into the pixels: one pass per offset
        u = np.floor((pts[:, 0] - x0) * scale).astype(int)  # the pixel Pillow's point takes
        v = np.floor(size[1] - 1 - (pts[:, 1] - y0) * scale).astype(int)
        pix = np.array(img)
        for du in range(-dot, dot + 1):
            for dv in range(-dot, dot + 1):
                uu, vv = u + du, v + dv
                ok = (uu >= 0) & (uu < size[0]) & (vv >= 0) & (vv < size[1])
                pix[vv[ok], uu[ok]] = POINT
        img = Image.fromarray(pix)
        draw = ImageDraw.Draw(img)
    for x1, y1, x2, y2 in segs:
        draw.line([px(x1, y1), px(x2, y2)], fill=LINE, width=line_w)
    home = next((o for o in data.objects if o.type == "RobotHome"), None)
    if home is not None:
        hx, hy = px(home.x, home.y)
        draw.ellipse([hx - ring, hy - ring, hx + ring, hy + ring], outline=HOME, width=line_w)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
