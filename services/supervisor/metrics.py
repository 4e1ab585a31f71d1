"""Run metrics from what ``brooks run`` recorded: ground truth, odometry and arbiter status.

All distances in m, times in s. ``min_clearance_m`` is the closest approach of the robot body to
any obstacle (from ``Truth.clearance``); the follow error is |clearance - set point| on the ticks
where follow won while in its FOLLOW state.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from brooks.messages import ArbiterStatus, Odom, Truth


def run_metrics(
    truth: list[Truth],
    odom: list[Odom],
    status: list[ArbiterStatus],
    ticks: int,
    dt: float,
    wall_time_s: float,
    follow_set_point: float = 0.5,
) -> dict:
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
    robots = sorted({t.robot for t in truth})
    if len(robots) > 1:
        metrics["per_robot"] = {
            r: {
                "min_clearance_m": min(t.clearance for t in truth if t.robot == r),
                "collision_ticks": sum(1 for t in truth if t.robot == r and t.collided),
                "distance_m": _distance([t for t in truth if t.robot == r]),
            }
            for r in robots
        }
    metrics.update(behaviour_metrics(truth, status, follow_set_point))
    return metrics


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

    Going once round a shape (the seed's edge-following tests) gives about +-360 per lap; a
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


def behaviour_metrics(truth: list[Truth], status: list[ArbiterStatus], set_point: float) -> dict:
    """Share of ticks won per behaviour, follow error, avoid activations and first avoid turn."""
    if not status:
        return {}
    wins = Counter(s.winner or "none" for s in status)
    names = sorted({b.name for s in status for b in s.behaviours} | set(wins) - {"none"})
    share = {n: round(wins.get(n, 0) / len(status), 6) for n in names}
    share["none"] = round(wins.get("none", 0) / len(status), 6)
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
                errors.append(abs(c - set_point))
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
