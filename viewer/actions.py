"""What the dashboard's buttons do: supervisor and simulator requests, and map downloads.

Every request is a Zenoh ``get`` with a short timeout, run from viser's GUI thread pool (never
from a Zenoh callback, never from the render loop), and answers a one-line text for the user.
"""

from __future__ import annotations

import io
import logging

import zenoh
from brooks.viewer.text import cell
from PIL import Image, ImageDraw

from brooks import bus
from brooks.keys import Keys
from brooks.mapfile import MapData, format_map
from brooks.messages import Reply, SimControl, SupervisorReply, SupervisorRequest

log = logging.getLogger("brooks.viewer")

TIMEOUT = 2.0
"""s to wait for a supervisor or simulator answer."""
MESSAGE = 200
"""Characters of an answer's message shown to the user (clipped, markdown escaped)."""


class Actions:
    """Sends the dashboard's requests on ``session``."""

    def __init__(self, session: zenoh.Session, keys: Keys, timeout: float = TIMEOUT):
        self.session, self.keys, self.timeout = session, keys, timeout

    def sim(self, op: str) -> str:
        """``pause``, ``resume`` or ``reset`` the simulation; returns the answer as text."""
        try:
            replies = bus.request(
                self.session,
                self.keys.sim_control(),
                SimControl(op=op),
                Reply,
                timeout=self.timeout,
            )
        except zenoh.ZError as exc:
            return f"sim {op}: {exc}"
        if not replies:
            return f"sim {op}: no simulator answered"
        r = replies[0]
        return f"sim {op}: {'ok' if r.ok else 'refused'} {cell(r.message, MESSAGE)}".strip()

    def supervise(self, op: str, name: str = "", impl: str = "") -> SupervisorReply | None:
        """One supervisor request; None when no supervisor answers."""
        try:
            replies = bus.request(
                self.session,
                self.keys.supervisor(),
                SupervisorRequest(op=op, name=name, impl=impl),
                SupervisorReply,
                timeout=self.timeout,
            )
        except zenoh.ZError as exc:
            log.warning("supervisor %s failed: %s", op, exc)
            return None
        return replies[0] if replies else None

    def service_name(self, behaviour: str, robot: str = "r0") -> str:
        """The supervisor's service running ``behaviour`` on ``robot``: ``avoid`` for r0,
        ``avoid.r1`` for r1 (the supervisor's naming); the plain name if none is listed."""
        want = behaviour if robot in ("", "r0") else f"{behaviour}.{robot}"
        reply = self.supervise("list")
        names = {s.name for s in (reply.services or [])} if reply is not None else set()
        return want if want in names or behaviour not in names else behaviour

    def behaviour(self, op: str, behaviour: str, impl: str = "", robot: str = "r0") -> str:
        """``kill``, ``start``, ``restart`` or ``swap`` (to ``impl``) one robot's behaviour."""
        name = self.service_name(behaviour, robot)
        reply = self.supervise(op, name, impl)
        if reply is None:
            return f"{op} {behaviour}: no supervisor answered"
        answer = cell(reply.message, MESSAGE)
        return f"{op} {cell(name)}: {'ok' if reply.ok else 'refused'} {answer}".strip()


def map_data(name: str, points: list[float], lines: list[float]) -> MapData:
    """The mapper's map (flat m lists) as MapData, for ``format_map``."""
    pts = list(zip(points[0::2], points[1::2], strict=False))
    lns = [tuple(lines[i : i + 4]) for i in range(0, len(lines) - 3, 4)]
    return MapData(name=name, lines=lns, points=pts)


def map_file(name: str, points: list[float], lines: list[float]) -> bytes:
    """A ``.map`` file (mm) of the current map."""
    return format_map(map_data(name, points, lines)).encode()


def render_png(
    points: list[float],
    lines: list[float],
    walls: list[float] = (),
    scale: float = 50.0,
    margin: float = 0.5,
) -> bytes:
    """PNG of the map, ``scale`` px per m, +y up: true walls light grey, map lines dark, points
    black. Empty maps give a small blank image."""
    xs = list(points[0::2]) + list(lines[0::2]) + list(walls[0::2])
    ys = list(points[1::2]) + list(lines[1::2]) + list(walls[1::2])
    if not xs:
        xs, ys = [0.0], [0.0]
    x0, y0 = min(xs) - margin, min(ys) - margin
    w = int((max(xs) + margin - x0) * scale) + 1
    h = int((max(ys) + margin - y0) * scale) + 1
    w, h = min(max(w, 16), 8000), min(max(h, 16), 8000)
    img = Image.new("RGB", (w, h), "white")
    draw = ImageDraw.Draw(img)

    def px(x: float, y: float) -> tuple[float, float]:
        return (x - x0) * scale, h - 1 - (y - y0) * scale

    for i in range(0, len(walls) - 3, 4):
        draw.line([px(*walls[i : i + 2]), px(*walls[i + 2 : i + 4])], fill=(200, 200, 200), width=3)
    for i in range(0, len(lines) - 3, 4):
        draw.line([px(*lines[i : i + 2]), px(*lines[i + 2 : i + 4])], fill=(110, 0, 110), width=2)
    for x, y in zip(points[0::2], points[1::2], strict=False):
        u, v = px(x, y)
        draw.rectangle([u - 1, v - 1, u + 1, v + 1], fill=(0, 0, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
