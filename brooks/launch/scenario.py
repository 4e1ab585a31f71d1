"""Scenario files for ``brooks run``: a TOML table of stack options, a tick count and checks.

    description = "avoid: drive head-on at the box"
    map = "arena"                 # built-in name or a path (relative to the scenario file)
    ticks = 600
    seed = 1
    mode = "lockstep"
    behaviours = ["avoid", "cruise"]
    start = { x = 2.5, y = 3.0, theta_deg = 0 }   # or [x, y, theta_rad]
    centre = { x = 6.0, y = 6.0, r = 3.5 }        # a shape's middle, m: the centre_* metrics
    [params.cruise]
    vel = 0.2
    [expect]                       # metric = "OP VALUE"; dotted names reach into tables
    min_clearance_m = ">= 0.10"
    centre_orbit_deg = ">= 20 and < 90"   # a range: both must hold
    "behaviour_share.avoid" = "> 0"
    avoid_first_state = "== TURN_LEFT"
    [[events]]                     # at run step `tick`: kill, start, restart, swap, reset, ...
    tick = 200
    op = "swap"
    name = "wander"
    impl = "cruise"

See docs/scenarios.md ("Events").
"""

from __future__ import annotations

import math
import operator
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from brooks.codec import MAX_NAME
from brooks.keys import check_chunk
from brooks.launch.table import StackOptions

KNOWN = {
    "description",
    "map",
    "ticks",
    "seed",
    "mode",
    "speed",
    "behaviours",
    "start",
    "model",
    "robots",
    "params",
    "expect",
    "mapper",
    "sonar",
    "odom_error",
    "events",
    "centre",
}
SCHEDULED_OPS = ("kill", "start", "restart", "swap", "reset", "pause")
"""Events the scenario asks for: their effects for a bounded number of ticks are no fault."""
FAULT_OPS = ("sigstop", "sigcont", "sigkill")
"""Faults injected on purpose (the signal sent to the service's process): never excused, so a
run with one fails unless nothing noticed it (used to test that faults are noticed)."""
EVENT_KEYS = {"tick", "op", "name", "impl", "seconds"}
MAX_EVENTS = 10_000
OPS = {
    ">=": operator.ge,
    "<=": operator.le,
    ">": operator.gt,
    "<": operator.lt,
    "==": operator.eq,
    "!=": operator.ne,
}


class ScenarioError(ValueError):
    """A scenario file that cannot be read or says something invalid (``brooks run`` exits 2)."""


@dataclass(frozen=True)
class Event:
    """One scheduled step of a scenario, fired when the run reaches run step ``tick``.

    ``name``: the service (kill, start, restart, swap and the fault ops); ``impl``: the
    behaviour swapped in; ``seconds``: wall time a ``pause`` holds the simulator.
    """

    tick: int
    op: str
    name: str = ""
    impl: str = ""
    seconds: float = 0.0

    @property
    def scheduled(self) -> bool:
        """True for an event whose effects the run excuses (not a fault op)."""
        return self.op in SCHEDULED_OPS

    def label(self) -> str:
        """The event in a few words, as a log line or a fault names it (``swap follow cruise``)."""
        what = {"swap": f"swap {self.name} {self.impl}", "pause": f"pause {self.seconds:g} s"}
        return what.get(self.op, f"{self.op} {self.name}".strip())


@dataclass
class Scenario:
    """A run ``brooks run`` carries out: the stack, its length, its checks and its events."""

    options: StackOptions
    ticks: int = 600
    description: str = ""
    expect: dict[str, str] = field(default_factory=dict)
    events: tuple[Event, ...] = ()
    centre: tuple[float, float, float] | None = None  # x, y, r m (brooks.launch.seedmetrics)


def _start(value, source) -> tuple[float, float, float]:
    if isinstance(value, list) and len(value) == 3:
        return float(value[0]), float(value[1]), float(value[2])
    if isinstance(value, dict) and {"x", "y"} <= set(value):
        theta = value.get("theta", math.radians(value.get("theta_deg", 0.0)))
        return float(value["x"]), float(value["y"]), float(theta)
    raise ScenarioError(f"{source}: start: expected [x, y, theta_rad] or {{x, y, theta_deg}}")


def _centre(value, source) -> tuple[float, float, float]:
    if isinstance(value, dict) and set(value) == {"x", "y", "r"}:
        x, y, r = (value[k] for k in ("x", "y", "r"))
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in (x, y, r)):
            if math.isfinite(x) and math.isfinite(y) and math.isfinite(r) and r > 0:
                return float(x), float(y), float(r)
    raise ScenarioError(f"{source}: centre: expected {{x, y, r}} in m with r > 0")


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario ``.toml``; ScenarioError naming the file for anything wrong in it."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    unknown = set(data) - KNOWN
    if unknown:
        raise ScenarioError(f"{path}: unknown keys {sorted(unknown)}")
    opts = {}
    for key in ("model", "robots", "seed", "mode", "speed", "mapper", "sonar", "odom_error"):
        if key in data:
            opts[key] = data[key]
    if "map" in data:
        m = str(data["map"])
        opts["map"] = m if "/" not in m and not m.endswith(".map") else str(path.parent / m)
    if "behaviours" in data:
        opts["behaviours"] = tuple(data["behaviours"])
    if "start" in data:
        opts["start"] = _start(data["start"], path)
    if "params" in data:
        opts["params"] = {b: {k: str(v) for k, v in kv.items()} for b, kv in data["params"].items()}
    expect = {str(k): str(v) for k, v in data.get("expect", {}).items()}
    for k, v in expect.items():
        parse_checks(v, f"{path}: expect.{k}")
    ticks = int(data.get("ticks", 600))
    events = parse_events(data.get("events", []), f"{path}: events")
    check_event_ticks(events, ticks, f"{path}: events")
    centre = _centre(data["centre"], path) if "centre" in data else None
    return Scenario(
        StackOptions(viewer=False, **opts),
        ticks,
        str(data.get("description", "")),
        expect,
        events,
        centre,
    )


def parse_events(items, where: str = "events") -> tuple[Event, ...]:
    """``[[events]]`` tables -> Events sorted by tick (stable: same-tick events keep their
    order); ScenarioError naming the entry for anything malformed."""
    if not isinstance(items, list) or len(items) > MAX_EVENTS:
        raise ScenarioError(f"{where}: expected at most {MAX_EVENTS} [[events]] tables")
    out = []
    for i, item in enumerate(items):
        here = f"{where}[{i}]"
        if not isinstance(item, dict):
            raise ScenarioError(f"{here}: expected a table")
        unknown = set(item) - EVENT_KEYS
        if unknown:
            raise ScenarioError(f"{here}: unknown keys {sorted(unknown)}")
        tick, op = item.get("tick"), item.get("op")
        if type(tick) is not int or tick < 0:
            raise ScenarioError(f"{here}: tick: expected an integer >= 0")
        if op not in SCHEDULED_OPS + FAULT_OPS:
            raise ScenarioError(f"{here}: op: one of {', '.join(SCHEDULED_OPS + FAULT_OPS)}")
        name, impl = item.get("name", ""), item.get("impl", "")
        takes_name = op not in ("reset", "pause")
        for key, value, wanted in (("name", name, takes_name), ("impl", impl, op == "swap")):
            if not wanted and value:
                raise ScenarioError(f"{here}: {op} takes no {key}")
            if wanted and not _safe_name(value):
                raise ScenarioError(
                    f"{here}: {key}: expected a service name of letters, digits, _ - . "
                    f"(at most {MAX_NAME} characters)"
                )
        if name == "sim" and op in ("kill", "sigstop", "sigkill"):
            raise ScenarioError(
                f"{here}: {op} sim: no tick passes while the simulator is down or stopped, so "
                f'no later event could fire; use op = "restart" (or "reset")'
            )
        seconds = item.get("seconds", 1.0 if op == "pause" else 0.0)
        if op != "pause" and "seconds" in item:
            raise ScenarioError(f"{here}: only pause takes seconds")
        number = isinstance(seconds, int | float) and not isinstance(seconds, bool)
        if not number or not 0 <= seconds <= 600:
            raise ScenarioError(f"{here}: seconds: expected 0-600 (s, wall)")
        out.append(Event(tick, op, name, impl, float(seconds)))
    return tuple(sorted(out, key=lambda e: e.tick))


def check_event_ticks(events, ticks: int, where: str = "events") -> None:
    """Every event must fall within the run (run steps 0..ticks-1)."""
    late = [e for e in events if e.tick >= ticks]
    if late:
        raise ScenarioError(
            f"{where}: {late[0].label()} at tick {late[0].tick} is not before the run's end "
            f"(ticks = {ticks})"
        )


def _safe_name(value) -> bool:
    if not isinstance(value, str) or not value or len(value) > MAX_NAME:
        return False
    try:
        check_chunk(value, "name")
    except ValueError:
        return False
    return True


def parse_check(text: str, where: str = "check"):
    """An ``[expect]`` value ``"OP VALUE"`` -> (OP, VALUE text); ScenarioError otherwise. A
    range ``"OP VALUE and OP VALUE"`` is checked part by part (``parse_checks``)."""
    parts = parse_checks(text, where)
    return parts[0]


def parse_checks(text: str, where: str = "check") -> list[tuple[str, str]]:
    """``"OP VALUE [and OP VALUE ...]"`` -> [(OP, VALUE text), ...]; ScenarioError otherwise."""
    out = []
    for part in text.split(" and "):
        bits = part.split(None, 1)
        if len(bits) != 2 or bits[0] not in OPS:
            raise ScenarioError(f"{where}: expected 'OP VALUE' with OP in {' '.join(OPS)}")
        out.append((bits[0], bits[1].strip()))
    return out


def lookup(metrics: dict, dotted: str):
    """The value of a dotted metric name (``behaviour_share.avoid``); None if it is absent."""
    value = metrics
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def holds(op: str, want: str, actual) -> bool:
    """``actual OP want``: numerically when ``want`` is a number, else as text; False for an
    absent (None) metric."""
    if actual is None:
        return False
    try:
        return bool(OPS[op](float(actual), float(want)))
    except (TypeError, ValueError):
        return bool(OPS[op](str(actual), want))


def evaluate(metrics: dict, expect: dict[str, str]) -> list[dict]:
    """One row per check: metric, want, actual, ok (a range holds when every part does)."""
    rows = []
    for name, text in expect.items():
        actual = lookup(metrics, name)
        ok = all(holds(op, want, actual) for op, want in parse_checks(text))
        rows.append({"metric": name, "want": text, "actual": actual, "ok": ok})
    return rows
