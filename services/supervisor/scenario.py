"""Scenario files for ``brooks run``: a TOML table of stack options, a tick count and checks.

    description = "avoid: drive head-on at the box"
    map = "arena"                 # built-in name or a path (relative to the scenario file)
    ticks = 600
    seed = 1
    mode = "lockstep"
    behaviours = ["avoid", "cruise"]
    start = { x = 2.5, y = 3.0, theta_deg = 0 }   # or [x, y, theta_rad]
    [params.cruise]
    vel = 0.2
    [expect]                       # metric = "OP VALUE"; dotted names reach into tables
    min_clearance_m = ">= 0.10"
    "behaviour_share.avoid" = "> 0"
    avoid_first_state = "== TURN_LEFT"

See docs/scenarios.md.
"""

from __future__ import annotations

import math
import operator
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from services.supervisor.table import StackOptions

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
}
OPS = {
    ">=": operator.ge,
    "<=": operator.le,
    ">": operator.gt,
    "<": operator.lt,
    "==": operator.eq,
    "!=": operator.ne,
}


class ScenarioError(ValueError):
    pass


@dataclass
class Scenario:
    options: StackOptions
    ticks: int = 600
    description: str = ""
    expect: dict[str, str] = field(default_factory=dict)


def _start(value, source) -> tuple[float, float, float]:
    if isinstance(value, list) and len(value) == 3:
        return float(value[0]), float(value[1]), float(value[2])
    if isinstance(value, dict) and {"x", "y"} <= set(value):
        theta = value.get("theta", math.radians(value.get("theta_deg", 0.0)))
        return float(value["x"]), float(value["y"]), float(theta)
    raise ScenarioError(f"{source}: start: expected [x, y, theta_rad] or {{x, y, theta_deg}}")


def load_scenario(path: str | Path) -> Scenario:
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
        parse_check(v, f"{path}: expect.{k}")
    return Scenario(
        StackOptions(viewer=False, **opts),
        int(data.get("ticks", 600)),
        str(data.get("description", "")),
        expect,
    )


def parse_check(text: str, where: str = "check"):
    parts = text.split(None, 1)
    if len(parts) != 2 or parts[0] not in OPS:
        raise ScenarioError(f"{where}: expected 'OP VALUE' with OP in {' '.join(OPS)}")
    return parts[0], parts[1]


def lookup(metrics: dict, dotted: str):
    value = metrics
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def evaluate(metrics: dict, expect: dict[str, str]) -> list[dict]:
    """One row per check: metric, want, actual, ok."""
    rows = []
    for name, text in expect.items():
        op, want = parse_check(text)
        actual = lookup(metrics, name)
        try:
            target = float(want)
            ok = actual is not None and OPS[op](float(actual), target)
        except (TypeError, ValueError):
            ok = actual is not None and OPS[op](str(actual), want)
        rows.append({"metric": name, "want": text, "actual": actual, "ok": bool(ok)})
    return rows
