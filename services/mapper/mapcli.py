"""``brooks map``: inspect, render and convert ``.map`` files, and save a running mapper's map.

    brooks map info FILE                 counts, bounds (m) and start pose
    brooks map render FILE -o out.png    draw it (``--scale`` px per m)
    brooks map render FILE --over TRUE.map [--trace trace.csv] -o out.png
                                         the run figure: FILE over the true walls, the path
    brooks map convert FILE -o out.map   normalise (recount the header, mm integers)
    brooks map save [--robot r0] -o out.map|out.png [bus flags]   fetch the mapper's snapshot

A file that does not parse (a map or a trace) prints ``file:line: reason`` and exits 2; an
output that cannot be written prints ``file: cannot write: reason`` and exits 1.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from brooks import bus, node
from brooks.mapfile import MapError, from_flat, load_map, save_map
from brooks.mapimage import SCALE, render_png
from brooks.messages import MapSnapshot, RobotInfo
from brooks.runplot import TraceError, draw_run, read_trace


def _load(path: str):
    try:
        return load_map(path)
    except MapError as exc:
        print(str(exc), file=sys.stderr)
        return None


def cmd_info(args) -> int:
    """Print a map's counts, bounds (m) and start pose; 2 if it does not parse."""
    data = _load(args.file)
    if data is None:
        return 2
    (x0, y0), (x1, y1) = data.bounds()
    sx, sy, sth = data.start_pose()
    print(f"file: {args.file}")
    print(f"lines: {len(data.lines)}")
    print(f"points: {len(data.points)}")
    print(f"objects: {len(data.objects)}")
    print(f"bounds_m: {x0:.3f} {y0:.3f} {x1:.3f} {y1:.3f}")
    print(f"start_pose: {sx:.3f} {sy:.3f} {math.degrees(sth):.1f}deg")
    return 0


def cmd_write(args) -> int:
    """``render`` (a PNG at ``--scale`` px per m, or with ``--over``/``--trace`` the run figure
    of brooks/runplot.py) or ``convert`` (``save_map`` by suffix) a map file to ``--output``;
    2 if an input does not parse, 1 if the output cannot be written."""
    data = _load(args.file)
    if data is None:
        return 2
    figure = args.cmd == "render" and (args.over or args.trace)
    truth = _load(args.over) if figure and args.over else None
    if figure and args.over and truth is None:
        return 2
    try:
        rows = read_trace(args.trace) if figure and args.trace else []
    except TraceError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    try:
        if figure:
            title = f"{args.file} over {args.over}" if args.over else str(args.file)
            draw_run(args.output, truth.lines if truth else (), rows, data, title)
        elif args.cmd == "render":
            Path(args.output).write_bytes(render_png(data, scale=args.scale or SCALE))
        else:
            save_map(data, args.output)
    except OSError as exc:
        print(f"{args.output}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.output}")
    return 0


def cmd_save(args, bus_cfg: bus.BusConfig) -> int:
    """Fetch a running mapper's snapshot (and its robot's start pose as the RobotHome) and write
    it as ``.map`` or ``.png``; 1 if no mapper answers within ``--timeout`` s."""
    keys = bus_cfg.keys
    with bus.open_session(bus_cfg) as session:
        snaps = bus.request(
            session, keys.map_snapshot(args.robot), None, MapSnapshot, timeout=args.timeout
        )
        if not snaps:
            print(f"no mapper answered on {keys.map_snapshot(args.robot)}", file=sys.stderr)
            return 1
        infos = bus.request(session, keys.robot_info(args.robot), None, RobotInfo, timeout=2.0)
    snap = snaps[0]
    home = (infos[0].start_x, infos[0].start_y, infos[0].start_theta) if infos else None
    save_map(from_flat(snap.xy, snap.lines, home, name=args.robot), args.output)
    print(f"wrote {args.output}: {len(snap.xy) // 2} points, {len(snap.lines) // 4} lines")
    return 0


def cli(argv: list[str]) -> int:
    """``brooks map info|render|convert|save ...``; a bad flag exits 2, a bad file 2."""
    parser = argparse.ArgumentParser(prog="brooks map", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("info", help="counts, bounds and start pose")
    p.add_argument("file")
    p = sub.add_parser("render", help="draw a .map to PNG (with --over: over the true walls)")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True)
    p.add_argument(
        "--scale", type=node.positive(float), default=None, help="pixels per metre (default 50)"
    )
    p.add_argument("--over", metavar="TRUE.map", help="true walls to draw the map over")
    p.add_argument("--trace", metavar="trace.csv", help="a brooks run trace: the path to draw")
    render = p
    p = sub.add_parser("convert", help="normalise a .map")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True)
    p = sub.add_parser("save", help="save a running mapper's map (.map or .png)")
    p.add_argument("--robot", default="r0")
    p.add_argument("-o", "--output", required=True)
    p.add_argument(
        "--timeout", type=node.positive(float), default=5.0, help="s to wait for the mapper"
    )
    bus.add_bus_args(p, "viewer")
    args = parser.parse_args(argv)
    if args.cmd == "render" and args.scale is not None and (args.over or args.trace):
        render.error("--scale is for the plain picture; the figure of --over/--trace has one size")
    if args.cmd == "save":
        return cmd_save(args, bus.bus_from_args(args, p))
    return cmd_info(args) if args.cmd == "info" else cmd_write(args)
