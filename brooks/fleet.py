"""Fleet mode's shared parts: one process serves one role for many robots.

A fleet process (``brooks fleet behaviour|arbiter|mapper``) subscribes once to ``<ns>/*/...``
key expressions and hands each message to the per-robot adapter of the robot named in its key
(``Dispatch``); the adapters are the one-robot services' own nodes (``BehaviourNode``,
``ArbiterNode``, ``MapperNode``), one per robot, each with its own state, gate and lock. Which
robots a process serves is its set of *units*: ``{"robot": "r3", "gen": 0, ...}`` plus the role's
per-robot settings (a behaviour's ``seed``, a mapper's ``store``). The set comes from ``--unit``
flags and, under a supervisor, from a units file (``UnitsFile``) that the supervisor rewrites
to kill, start or restart one robot's unit; the process re-reads it when it changes and
``Reconciler`` drops and adds units to match. A changed ``gen`` restarts that unit. Each unit
holds the liveliness tokens a one-robot process would, so the arbiter, the lock-step simulator,
``brooks ps`` and the dashboard see a dropped unit exactly as a dead one-robot process.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from collections.abc import Callable
from pathlib import Path

from brooks.keys import is_chunk
from brooks.logs import clip

log = logging.getLogger("brooks.fleet")

MAX_UNITS = 1000
"""Most robots one fleet process serves (a units file with more is refused whole)."""
MAX_FILE = 1 << 20
"""bytes: the largest units file read."""
UNIT_FIELDS = {"robot": str, "gen": int, "seed": (int, type(None)), "store": str}
"""What a unit may carry, and the type of each field."""


def robot_of(ns: str, key: str) -> str:
    """The robot chunk of a per-robot key ``<ns>/<robot>/...``; "" for any other key."""
    head = ns + "/"
    if not key.startswith(head):
        return ""
    robot, sep, _ = key[len(head) :].partition("/")
    return robot if sep else ""


class Dispatch:
    """An ``Inbox`` ``on_message`` handler that passes ``(key, msg)`` to the handler of the
    robot named in the key; messages for robots not served are counted in ``ignored``.

    Handlers are added and removed from the control thread while Zenoh's threads call in,
    so the table is replaced whole (copy on write) and read without a lock."""

    def __init__(self, ns: str):
        self.ns = ns
        self.handlers: dict[str, Callable] = {}
        self.ignored = 0  # messages for a robot this process does not serve (not an error)
        self._lock = threading.Lock()

    def add(self, robot: str, handler: Callable) -> None:
        """Serve ``robot`` with ``handler(key, msg)`` from now on."""
        with self._lock:
            self.handlers = {**self.handlers, robot: handler}

    def remove(self, robot: str) -> None:
        """Stop passing ``robot``'s messages on (no error if it was not served)."""
        with self._lock:
            self.handlers = {r: h for r, h in self.handlers.items() if r != robot}

    def handler(self, key: str) -> Callable | None:
        """The handler for the robot of ``key``, or None (counted as ignored)."""
        found = self.handlers.get(robot_of(self.ns, key))
        if found is None:
            self.ignored += 1  # a racy count is fine: it is information only
        return found

    def __call__(self, key: str, msg) -> None:
        handler = self.handler(key)
        if handler is not None:
            handler(key, msg)


def add_unit_args(parser) -> None:
    """``--unit JSON`` (repeatable) and ``--units FILE``: the robots a fleet process serves."""
    parser.add_argument(
        "--unit",
        action="append",
        default=[],
        metavar="JSON",
        help='a robot to serve, e.g. \'{"robot": "r1", "seed": 1100}\' (repeatable)',
    )
    parser.add_argument(
        "--units",
        default=None,
        metavar="FILE",
        help='a units file ({"units": [...]}) re-read whenever it changes (the supervisor\'s)',
    )


def units_from_args(args, parser) -> dict[str, dict]:
    """The ``--unit`` flags as robot -> unit; a bad one exits 2 (``parser.error``)."""
    try:
        return parse_units(json.loads(text) for text in args.unit)
    except ValueError as exc:
        parser.error(f"--unit: {clip(exc)}")


def check_unit(unit) -> dict:
    """``unit`` as a clean dict (``gen`` 0 by default), or ValueError with a short reason."""
    if not isinstance(unit, dict):
        raise ValueError("a unit is a JSON object")
    unknown = sorted(set(unit) - set(UNIT_FIELDS))
    if unknown:
        raise ValueError(clip(f"unknown unit fields {unknown}"))
    out = {"gen": 0, **unit}
    for name, kind in UNIT_FIELDS.items():
        if name in out and (not isinstance(out[name], kind) or isinstance(out[name], bool)):
            raise ValueError(f"unit field {name}: wrong type")
    if not is_chunk(out.get("robot", "")):
        raise ValueError(clip(f"unit robot {out.get('robot')!r}: not a robot id"))
    if out["gen"] < 0 or len(out.get("store", "")) > 4096:
        raise ValueError("unit gen below 0 or store path too long")
    return out


def parse_units(items) -> dict[str, dict]:
    """Robot -> unit from a list of units (JSON objects); ValueError for a bad one, a repeated
    robot or more than ``MAX_UNITS``."""
    items = list(items)
    if len(items) > MAX_UNITS:
        raise ValueError(f"{len(items)} units, at most {MAX_UNITS}")
    out: dict[str, dict] = {}
    for item in items:
        unit = check_unit(item)
        if unit["robot"] in out:
            raise ValueError(f"robot {unit['robot']} given twice")
        out[unit["robot"]] = unit
    return out


def write_units(path: str | Path, units) -> None:
    """Write the units (a list of dicts) to ``path`` atomically: a reader sees the old file
    or the new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"units": list(units)}, sort_keys=True))
    os.replace(tmp, path)


class UnitsFile:
    """A units file, re-read when it changes: ``poll()`` gives the new robot -> unit map, or
    None when nothing changed or the file is bad (counted in ``bad`` and logged; the units
    served stay as they were). A missing file means no units."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.stamp: object = "unread"  # (mtime_ns, size, inode) last read; None: missing
        self.bad = 0

    @property
    def missing(self) -> bool:
        """True when the last poll found no file."""
        return self.stamp is None

    def poll(self) -> dict[str, dict] | None:
        """The units if the file changed since the last poll (first poll: always), else None."""
        try:
            st = self.path.stat()
            stamp = (st.st_mtime_ns, st.st_size, st.st_ino)
        except FileNotFoundError:
            stamp = None
        except OSError as exc:
            return self._bad(exc)
        if stamp == self.stamp:
            return None
        self.stamp = stamp
        if stamp is None:
            return {}
        try:
            if st.st_size > MAX_FILE:
                raise ValueError(f"{st.st_size} bytes, at most {MAX_FILE}")
            data = json.loads(self.path.read_text())
            if not isinstance(data, dict) or not isinstance(data.get("units"), list):
                raise ValueError('expected {"units": [...]}')
            return parse_units(data["units"])
        except (OSError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
            return self._bad(exc)

    def _bad(self, exc) -> None:
        self.bad += 1
        if self.bad <= 10 or self.bad % 100 == 0:
            log.warning("units file %s refused (#%d): %s", self.path, self.bad, clip(exc))
        return None


class Reconciler:
    """Keeps the units served equal to the units wanted: ``apply(wanted)`` drops every unit
    not wanted or changed (another ``gen``, seed or store), then adds what is missing, by
    ``add(unit) -> handle`` and ``drop(robot, handle)``. A failing ``add`` is logged and
    retried on the next ``apply`` of the same wish; a failing ``drop`` is logged and the unit
    forgotten all the same."""

    def __init__(self, add: Callable[[dict], object], drop: Callable[[str, object], None]):
        self._add, self._drop = add, drop
        self.units: dict[str, dict] = {}  # robot -> unit served
        self.handles: dict[str, object] = {}
        self.failures = 0

    def apply(self, wanted: dict[str, dict]) -> None:
        """Drop, then add, so that the units served are ``wanted``."""
        for robot in [r for r, u in self.units.items() if wanted.get(r) != u]:
            self.drop(robot)
        for robot, unit in wanted.items():
            if robot in self.units:
                continue
            try:
                handle = self._add(unit)
            except Exception:
                self.failures += 1
                log.exception("unit %s not started", robot)
                continue
            if handle is not None:  # None: not started (the process is stopping)
                self.units[robot], self.handles[robot] = unit, handle
                log.info("serving %s", robot)

    def drop(self, robot: str) -> None:
        """Stop serving ``robot`` now."""
        unit, handle = self.units.pop(robot, None), self.handles.pop(robot, None)
        if unit is None:
            return
        try:
            self._drop(robot, handle)
        except Exception:
            self.failures += 1
            log.exception("unit %s did not stop cleanly", robot)
        log.info("stopped serving %s", robot)

    def close(self) -> None:
        """Drop every unit (shutdown)."""
        for robot in list(self.units):
            self.drop(robot)


class UnitSource:
    """Where a fleet process's units come from: the ``--unit`` flags at start, then, with a
    units file, whatever the file says whenever it changes."""

    def __init__(self, initial: dict[str, dict], path: str | None = None):
        self.initial = initial
        self.file = UnitsFile(path) if path else None
        self.first = True

    def poll(self) -> dict[str, dict] | None:
        """The units wanted now if they changed, else None (a missing file: the flags')."""
        if self.file is None:
            first, self.first = self.first, False
            return dict(self.initial) if first else None
        wanted = self.file.poll()
        if wanted is not None and self.file.missing:
            return dict(self.initial)
        return wanted


def serve(
    stop: threading.Event,
    source: UnitSource,
    units: Reconciler,
    period: float = 0.1,
    tick: Callable[[], None] | None = None,
    poll_every: float = 0.1,
) -> None:
    """A fleet process's main loop: apply the units whenever they change (checked every
    ``poll_every`` s), call ``tick`` every ``period`` s, until ``stop``; then drop every unit."""
    import time

    next_poll = 0.0
    try:
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_poll:
                next_poll = now + poll_every
                wanted = source.poll()
                if wanted is not None:
                    units.apply(wanted)
            if tick is not None:
                tick()
            stop.wait(period)
    finally:
        units.close()
