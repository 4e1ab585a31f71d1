"""Run metrics from what ``brooks run`` recorded: ground truth, odometry and arbiter status.

All distances in m, times in s; a "tick" here is a run step (brooks/launch/recorder.py),
0..ticks. ``min_clearance_m`` is the closest approach of the robot body to any obstacle (from
``Truth.clearance``); the follow error is ``brooks.edges.follow_error`` of the true clearance
(|clearance - set point|) on the ticks where follow won while in its FOLLOW state: the metrics
score ground truth, while follow steers on its sonar estimate of the same distance. The control
counters say how well the robot was commanded: ``ticks_without_command`` (no ArbiterStatus),
``ticks_missing_required`` (a required behaviour absent: the command was a stop),
``ticks_late`` (a live behaviour did not answer in time).
``status_faults`` turns the same records into the faults that fail a run, minus what the
scenario's events excuse (``Excuses``).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from brooks.edges import SET_POINT, follow_error
from brooks.launch.table import scoped
from brooks.messages import ArbiterStatus, Odom, Truth


def run_metrics(
    truth: list[Truth],
    odom: list[Odom],
    status: list[ArbiterStatus],
    ticks: int,
    dt: float,
    wall_time_s: float,
    follow_set_point: float = SET_POINT,
    robots: list[str] | None = None,
) -> dict:
    """Every metric of docs/scenarios.md from the records of ticks 0..``ticks``; ``robots``
    (default: those in ``truth``) are the robots that should have been commanded."""
    robots = sorted(robots or {t.robot for t in truth} | {s.robot for s in status})
    metrics: dict = {
        "ticks": ticks,
        "sim_time_s": round(ticks * dt, 6),
        "wall_time_s": round(wall_time_s, 3),
        "min_clearance_m": min((t.clearance for t in truth), default=None),
        "collision_ticks": sum(1 for t in truth if t.collided),
        "stall_ticks": sum(1 for o in odom if o.stall),
        "distance_m": _distance(truth),
        "orbit_deg": orbit_deg(truth),
    }
    metrics.update(control_metrics(status, robots, ticks))
    if len(robots) > 1:
        metrics["per_robot"] = {
            r: {
                "min_clearance_m": min((t.clearance for t in truth if t.robot == r), default=None),
                "collision_ticks": sum(1 for t in truth if t.robot == r and t.collided),
                "distance_m": _distance([t for t in truth if t.robot == r]),
                **control_metrics([s for s in status if s.robot == r], [r], ticks),
            }
            for r in robots
        }
    metrics.update(behaviour_metrics(truth, status, follow_set_point, (ticks + 1) * len(robots)))
    return metrics


def late_rows(s: ArbiterStatus) -> list[str]:
    """Behaviours that were live at the tick but whose desire did not arrive by the deadline."""
    return [b.name for b in s.behaviours if b.alive and not b.answered]


def control_metrics(status: list[ArbiterStatus], robots: list[str], ticks: int) -> dict:
    """Ticks 0..``ticks`` in which some robot had no command, missed a required behaviour, or
    waited in vain for a live one."""
    have = {(s.robot, s.tick) for s in status}
    return {
        "ticks_without_command": sum(
            1 for k in range(ticks + 1) if any((r, k) not in have for r in robots)
        ),
        "ticks_missing_required": len({s.tick for s in status if s.missing}),
        "ticks_late": len({s.tick for s in status if late_rows(s)}),
    }


@dataclass
class Excuses:
    """What the scenario's events excuse: any fault in a ``window`` (first, last step), and a
    service's own absence while the scenario had it ``down`` (service -> [(first, last)])."""

    windows: list[tuple[int, int]] = field(default_factory=list)
    down: dict[str, list[tuple[int, int]]] = field(default_factory=dict)

    def excused(self, step: int, service: str = "") -> bool:
        """True if a fault of ``service`` at run step ``step`` is one the scenario asked for."""
        spans = self.windows + self.down.get(service, [])
        return any(a <= step <= b for a, b in spans)


def status_faults(
    status: list[ArbiterStatus], robots: list[str], ticks: int, excuses: Excuses | None = None
) -> list[tuple[int, str, str]]:
    """(first tick, service, what happened) for every fault in the arbiter's records that the
    scenario does not excuse: a tick without a command (the arbiter's), a required behaviour
    missing, a live behaviour late; one entry per service and kind, with its count."""
    excuses = excuses or Excuses()
    by_key = {(s.robot, s.tick): s for s in status}
    found: dict[tuple[str, str], list[int]] = {}

    def note(step: int, service: str, what: str) -> None:
        if not excuses.excused(step, service):
            found.setdefault((service, what), []).append(step)

    for r in robots:
        arbiter = scoped("arbiter", r)
        for k in range(ticks + 1):
            s = by_key.get((r, k))
            if s is None:
                note(k, arbiter, "gave no command")
                continue
            for name in s.missing:
                note(k, scoped(name, r), "was missing (required: the robot stopped)")
            for name in late_rows(s):
                note(k, scoped(name, r), "missed the arbiter's deadline (live, no desire)")
    out = []
    for (service, what), steps in found.items():
        count = f" ({len(steps)} ticks)" if len(steps) > 1 else ""
        out.append((steps[0], service, what + count))
    return sorted(out)


def _distance(truth: list[Truth]) -> float:
    total = 0.0
    last: dict[str, Truth] = {}
    for t in sorted(truth, key=lambda t: (t.robot, t.tick)):
        prev = last.get(t.robot)
        if prev is not None:
            total += math.hypot(t.x - prev.x, t.y - prev.y)
        last[t.robot] = t
    return round(total, 6)


def orbit_deg(truth: list[Truth]) -> float | None:
    """Signed angle (deg, CCW positive) the first robot's path sweeps around its own centroid.

    Going once round a shape (the report's edge-following tests) gives about +-360 per lap; a
    straight path sweeps at most 180, so a robot that leaves the shape stays well short of 360.
    None below 2 ticks.
    """
    robots = sorted({t.robot for t in truth})
    track = sorted((t for t in truth if robots and t.robot == robots[0]), key=lambda t: t.tick)
    if len(track) < 2:
        return None
    xy = np.array([(t.x, t.y) for t in track])
    angle = np.unwrap(np.arctan2(*(xy - xy.mean(axis=0)).T[::-1]))
    return round(float(np.degrees(angle[-1] - angle[0])), 3)


def behaviour_metrics(
    truth: list[Truth], status: list[ArbiterStatus], set_point: float, expected: int = 0
) -> dict:
    """Share of ticks won per behaviour, follow error (m, against ``set_point`` m), avoid
    activations and first avoid turn.

    The share is of ``expected`` robot-ticks (default: those with a status); ``none`` counts
    the ticks nobody had an opinion and the ticks with no controller at all (no status)."""
    total = max(expected, len(status))
    if not total:
        return {}
    wins = Counter(s.winner or "none" for s in status)
    names = sorted({b.name for s in status for b in s.behaviours} | set(wins) - {"none"})
    share = {n: round(wins.get(n, 0) / total, 6) for n in names}
    share["none"] = round((wins.get("none", 0) + total - len(status)) / total, 6)
    clearance = {(t.robot, t.tick): t.clearance for t in truth}
    errors = []
    activations = 0
    first_state = ""
    prev_winner: dict[str, str] = {}
    for s in sorted(status, key=lambda s: (s.robot, s.tick)):
        states = {b.name: b.state for b in s.behaviours}
        if s.winner == "follow" and states.get("follow") == "FOLLOW":
            c = clearance.get((s.robot, s.tick))
            if c is not None:
                errors.append(abs(follow_error(c, set_point)))
        if s.winner == "avoid" and prev_winner.get(s.robot) != "avoid":
            activations += 1
            if not first_state:
                first_state = states.get("avoid", "")
        prev_winner[s.robot] = s.winner
    out = {
        "behaviour_share": share,
        "avoid_activations": activations,
        "avoid_first_state": first_state,
        "follow_ticks": len(errors),
    }
    if errors:
        out["follow_error_mean_m"] = round(float(np.mean(errors)), 6)
        out["follow_error_p95_m"] = round(float(np.percentile(errors, 95)), 6)
    else:
        out["follow_error_mean_m"] = None
        out["follow_error_p95_m"] = None
    return out


def settle_faults(missing: list[tuple[str, int]], last: int, waited_s: float) -> list:
    """The fault of a status that never came (``Recorder.settle``'s ``missing``): per robot
    whose status of the last step ``last`` is missing, one line for the tail of missing steps
    (what was still in transit when the run ended); gaps earlier are ``status_faults``'."""
    out = []
    for r in sorted({r for r, _ in missing}):
        steps = {k for robot, k in missing if robot == r}
        if last not in steps:
            continue
        first = last
        while first - 1 in steps:
            first -= 1
        span = f"tick {last}" if first == last else f"ticks {first}-{last}"
        what = f"got no arbiter status of {span} of {r} in {waited_s:.1f} s after the run's end"
        out.append((first, "recorder", what))
    return out


def summary_lines(metrics: dict) -> list[str]:
    """A few lines for a person: length, clearance, collisions, who won how much, the map."""
    m = metrics
    clearance = m.get("min_clearance_m")
    near = "no ground truth" if clearance is None else f"least clearance {clearance:.3f} m"
    lines = [
        f"run: {m.get('ticks')} ticks ({m.get('sim_time_s')} s simulated, "
        f"{m.get('wall_time_s')} s wall), {m.get('ticks_recorded', 0)} recorded",
        f"path: {m.get('distance_m', 0.0):.2f} m, {near}, "
        f"{m.get('collision_ticks', 0)} collision ticks",
    ]
    share = sorted(m.get("behaviour_share", {}).items(), key=lambda kv: (-kv[1], kv[0]))
    if share:
        lines.append("won: " + ", ".join(f"{n} {v:.1%}" for n, v in share if v > 0))
    if "map_points" in m:
        cov, false = m.get("map_line_coverage"), m.get("map_line_false_frac")
        text = f"map: {m['map_points']} points"
        if cov is not None and false is not None:
            text += f", line coverage {cov:.2f}, false line share {false:.2f}"
        lines.append(text)
    checks = m.get("checks", [])
    if checks:
        held = sum(1 for c in checks if c["ok"])
        lines.append(f"checks: {held} of {len(checks)} held")
    return lines
