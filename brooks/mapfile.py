"""MobileSim / Mapper3 ``.map`` files (ArMap format): parse into SI, write back out.

The file is mm and degrees; ``MapData`` is m and rad. Header counts and bounds are hints and are
recounted. Anything malformed raises ``MapError`` naming the file, the line and the reason.
The format as Brooks reads and writes it: docs/maps.md.
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

BUILTIN = ("arena", "octagon", "square")
"""Built-in worlds shipped in brooks/worlds/ for the report's experiments."""


class MapError(ValueError):
    """A map file that cannot be read: ``file:line: reason``."""

    def __init__(self, source: str, line: int, reason: str):
        self.source, self.line, self.reason = source, line, reason
        super().__init__(f"{source}:{line}: {reason}" if line else f"{source}: {reason}")


@dataclass
class MapObject:
    """A ``Cairn:`` object: type, pose (m, rad), label, and optional extent (m)."""

    type: str
    x: float
    y: float
    theta: float
    label: str = ""
    extent: tuple[float, float, float, float] | None = None


@dataclass
class MapData:
    """A parsed map, SI units: walls are (x1, y1, x2, y2) in m."""

    name: str
    lines: list[tuple[float, float, float, float]] = field(default_factory=list)
    points: list[tuple[float, float]] = field(default_factory=list)
    objects: list[MapObject] = field(default_factory=list)
    header: dict[str, str] = field(default_factory=dict)

    def start_pose(self) -> tuple[float, float, float]:
        """MobileSim's rule: the first RobotHome, else the first Dock, else the map centre."""
        for kind in ("RobotHome", "Dock"):
            for obj in self.objects:
                if obj.type == kind:
                    return obj.x, obj.y, obj.theta
        (x0, y0), (x1, y1) = self.bounds()
        return (x0 + x1) / 2, (y0 + y1) / 2, 0.0

    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((min x, min y), (max x, max y)) over lines and points, m."""
        xs = [c for ln in self.lines for c in (ln[0], ln[2])] + [p[0] for p in self.points]
        ys = [c for ln in self.lines for c in (ln[1], ln[3])] + [p[1] for p in self.points]
        if not xs:
            return (0.0, 0.0), (0.0, 0.0)
        return (min(xs), min(ys)), (max(xs), max(ys))


def _numbers(text: str, count: int, source: str, lineno: int, what: str) -> list[float]:
    parts = text.split()
    if len(parts) < count:
        raise MapError(source, lineno, f"{what}: expected {count} numbers, got {len(parts)}")
    try:
        values = [float(p) for p in parts[:count]]
    except ValueError:
        raise MapError(source, lineno, f"{what}: not a number in {text.strip()!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise MapError(source, lineno, f"{what}: value not finite in {text.strip()!r}")
    return values


def _parse_cairn(rest: str, source: str, lineno: int) -> MapObject:
    try:
        parts = shlex.split(rest, posix=True)
    except ValueError as exc:
        raise MapError(source, lineno, f"Cairn: {exc}") from None
    if len(parts) < 4:
        raise MapError(source, lineno, "Cairn: expected TYPE X Y THETA ...")
    kind = parts[0]
    x, y, th = _numbers(" ".join(parts[1:4]), 3, source, lineno, f"Cairn {kind}")
    label = parts[6] if len(parts) > 6 else ""
    extent = None
    if len(parts) >= 11:
        try:
            e = [float(v) / 1000.0 for v in parts[7:11]]
            extent = (e[0], e[1], e[2], e[3])
        except ValueError:
            extent = None
    return MapObject(kind, x / 1000.0, y / 1000.0, math.radians(th), label, extent)


def parse_map(text: str, source: str = "<map>") -> MapData:
    """Parse ``.map`` text; raise MapError(source, line, reason) on anything malformed."""
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("2D-Map"):
        raise MapError(source, 1, "first line must be '2D-Map' (or 2D-Map-Ex...)")
    data = MapData(name=Path(source).stem)
    section = None
    for lineno, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line:
            continue
        if "\x00" in line:
            raise MapError(source, lineno, "binary data (NUL byte)")
        if line in ("LINES", "DATA"):
            section = line
            continue
        if section is None or line.split()[0].endswith(":"):
            key, sep, rest = line.partition(":")
            if not sep:
                raise MapError(source, lineno, f"expected 'Key: value' header, got {line!r}")
            if key == "Cairn":
                data.objects.append(_parse_cairn(rest, source, lineno))
            else:
                data.header[key] = rest.strip()
            continue
        if section == "LINES":
            x1, y1, x2, y2 = _numbers(line, 4, source, lineno, "LINES row")
            if len(line.split()) != 4:
                raise MapError(source, lineno, f"LINES row: expected 4 numbers in {line!r}")
            data.lines.append((x1 / 1000.0, y1 / 1000.0, x2 / 1000.0, y2 / 1000.0))
        else:
            x, y = _numbers(line, 2, source, lineno, "DATA row")
            if len(line.split()) != 2:
                raise MapError(source, lineno, f"DATA row: expected 2 numbers in {line!r}")
            data.points.append((x / 1000.0, y / 1000.0))
    declared = data.header.get("NumLines")
    if declared is not None and declared.strip().isdigit() and int(declared) > len(data.lines):
        # Counts are hints, but a file with fewer rows than it declares was cut short.
        raise MapError(
            source, len(lines), f"truncated: NumLines {declared} but {len(data.lines)} LINES rows"
        )
    declared = data.header.get("NumPoints")
    if declared is not None and declared.strip().isdigit() and int(declared) > len(data.points):
        raise MapError(
            source, len(lines), f"truncated: NumPoints {declared} but {len(data.points)} DATA rows"
        )
    return data


def load_map(name_or_path: str | Path) -> MapData:
    """Load a built-in world by name (``arena``, ``octagon``, ``square``) or a ``.map`` path."""
    name = str(name_or_path)
    if name in BUILTIN:
        text = resources.files("brooks.worlds").joinpath(f"{name}.map").read_text()
        return parse_map(text, f"{name}.map")
    path = Path(name)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MapError(str(path), 0, f"cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse_map(text, str(path))


def _mm(v: float) -> str:
    return f"{round(v * 1000.0):d}"


def format_map(data: MapData) -> str:
    """Write MapData as ``.map`` text (mm, degrees) that Brooks and MobileSim can load."""
    out = ["2D-Map"]
    if data.lines:
        (x0, y0), (x1, y1) = data.bounds()
        out.append(f"LineMinPos: {_mm(x0)} {_mm(y0)}")
        out.append(f"LineMaxPos: {_mm(x1)} {_mm(y1)}")
    out.append(f"NumLines: {len(data.lines)}")
    out.append(f"NumPoints: {len(data.points)}")
    for obj in data.objects:
        row = (
            f"Cairn: {obj.type} {_mm(obj.x)} {_mm(obj.y)} "
            f'{math.degrees(obj.theta):.1f} "" ICON "{obj.label}"'
        )
        if obj.extent is not None:
            row += " " + " ".join(_mm(v) for v in obj.extent)
        out.append(row)
    out.append("LINES")
    out += [" ".join(_mm(v) for v in ln) for ln in data.lines]
    out.append("DATA")
    out += [f"{_mm(x)} {_mm(y)}" for x, y in data.points]
    return "\n".join(out) + "\n"


def from_flat(
    xy, lines, home: tuple[float, float, float] | None = None, name: str = "map"
) -> MapData:
    """A MapData from flat (or (N, 2) / (L, 4)) points and lines, m, as a ``MapSnapshot``
    carries them; ``home`` (x m, y m, theta rad) becomes a RobotHome object."""
    data = MapData(name=name, lines=_rows(lines, 4), points=_rows(xy, 2))
    if home is not None:
        data.objects.append(MapObject("RobotHome", home[0], home[1], home[2], "Home"))
    return data


def _rows(flat, width: int) -> list[tuple[float, ...]]:
    """Rows of ``width`` floats from a flat or 2-D sequence; ValueError if it does not divide."""
    return [tuple(row) for row in np.asarray(flat, dtype=float).reshape(-1, width).tolist()]


def save_map(data: MapData, path: str | Path) -> None:
    """Write ``.map`` text, or a PNG (brooks.mapimage) when ``path`` ends in ``.png``."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        from brooks.mapimage import render_png  # Pillow only for pictures; mapimage needs us

        path.write_bytes(render_png(data))
    else:
        path.write_text(format_map(data))
