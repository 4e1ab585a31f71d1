"""Metrics for the seed report's claims: avoid's turns, follow's weave, a shape's orbit, wander.

``brooks run`` adds these to metrics.json beside ``brooks.launch.metrics`` so a scenario's
``[expect]`` can check what the seed report (its section 5, Figs. 7 and 12-15) says, and
``brooks report`` can set each claim beside the figure (docs/experiments.md). They read the same
records: ground truth, odometry and the arbiter's status of run steps 0..N, of the first robot.
Distances in m, angles in degrees (CCW positive), as the rest of metrics.json.

- **avoid turns**: a *spell* of avoid is a run of consecutive ticks it won; its turn is the
  true heading change from the spell's first tick to the tick after its last.
  ``avoid_first_turn_deg``, ``avoid_second_turn_deg`` (signed) and ``avoid_max_turn_deg``
  (largest magnitude); with a centre, ``avoid_centre_dist_min_m``: the nearest to the centre
  any spell began (m; beyond the path's distance along the sides means: only at corners).
- **follow weave**: on the ticks follow won in state FOLLOW, in spells of consecutive ticks, the
  distance error e = true clearance - set point is taken against path length; its slow part (a
  moving average over ``WEAVE_WINDOW_M`` of path) is removed, and the rest r is the weave.
  ``follow_weave_amp_m`` = sqrt(2) x RMS(r) (a sine's amplitude from its RMS) and
  ``follow_weave_wavelength_m`` = scored path / upward zero crossings of r.
- **follow side**: ``follow_far_share``, the share of those FOLLOW ticks farther from the edge
  than the set point, and ``follow_error_signed_mean_m`` (+ too far), for the report's "past its
  set point at all times".
- **centre**: with a scenario ``centre = {x, y, r}`` (the shape's middle, m),
  ``centre_orbit_deg`` is the signed angle the path sweeps round it while within ``r`` (about
  360 per lap; steps out of ``r`` add nothing, so a path that leaves the shape and goes round
  the enclosure does not count), ``centre_inside_share`` the share of ticks within ``r``
  of it, ``centre_dist_max_m`` the farthest the path went from it.
- **wander** (when a behaviour ``wander`` runs): its legs (runs of state FORWARD) and turns
  (runs of TURN_LEFT / TURN_RIGHT) from the status, measured by odometry as wander measures
  them, set against the draws of its own random source (replayed from its seed: the k-th leg's
  distance and the k-th turn's angle), so the run shows the report's 0.5-1.5 m, 20-159 deg
  and "odd right, even left" (docs/experiments.md). A leg or turn is *clean* when wander won
  every tick of it (nothing else steered); only clean ones are scored for length and angle.
"""

from __future__ import annotations

import math

import numpy as np

from brooks.behaviour import behaviour_seed, make_behaviour, parse_value

WEAVE_WINDOW_M = 2.0
"""m of path: the moving average that is the follow error's slow part (twice the ~1 m weave)."""
MIN_LEG_TICKS = 2
"""A leg or turn shorter than this many ticks is not scored (a leg that ended at once)."""


def seed_metrics(
    truth,
    odom,
    status,
    opts=None,
    centre: tuple[float, float, float] | None = None,
    set_point: float = 0.5,
) -> dict:
    """All the seed-claim metrics of the first robot (see the module docstring); ``opts``
    (StackOptions: behaviours, seed, params) says whether and how wander ran."""
    behaviours = opts.behaviours if opts is not None else ()
    seed = opts.seed if opts is not None else 1
    params = opts.params if opts is not None else {}
    robots = sorted({t.robot for t in truth})
    if not robots:
        return {}
    r0 = robots[0]
    truth = sorted((t for t in truth if t.robot == r0), key=lambda t: t.tick)
    odom = sorted((o for o in odom if o.robot == r0), key=lambda o: o.tick)
    status = sorted((s for s in status if s.robot == r0), key=lambda s: s.tick)
    out = avoid_turns(truth, status, centre)
    out.update(follow_weave(truth, status, set_point))
    out.update(follow_side(truth, status, set_point))
    if centre is not None:
        out.update(centre_metrics(truth, centre))
    if "wander" in behaviours:
        slot = list(behaviours).index("wander")
        given = {k: parse_value(v) for k, v in (params or {}).get("wander", {}).items()}
        wander = make_behaviour("wander", params=given, seed=behaviour_seed(seed, 0, slot))
        out.update(wander_metrics(odom, status, wander))
    return out


def spells(ticks: list[int]) -> list[list[int]]:
    """Sorted ticks -> runs of consecutive ticks."""
    out: list[list[int]] = []
    for k in ticks:
        if out and k == out[-1][-1] + 1:
            out[-1].append(k)
        else:
            out.append([k])
    return out


def avoid_turns(truth, status, centre: tuple[float, float, float] | None = None) -> dict:
    """``avoid_first_turn_deg``, ``avoid_second_turn_deg``, ``avoid_max_turn_deg`` (None when
    avoid did not win that many spells) and, with ``centre``, ``avoid_centre_dist_min_m``."""
    by_tick = {t.tick: t for t in truth}
    turns, starts = [], []
    for run in spells([s.tick for s in status if s.winner == "avoid"]):
        end = run[-1] + 1 if run[-1] + 1 in by_tick else run[-1]
        poses = [by_tick[k] for k in range(run[0], end + 1) if k in by_tick]
        if len(poses) >= 2:  # a tick without a true pose (a lost Truth) is skipped, not a crash
            path = [p.theta for p in poses]
            turns.append(float(np.degrees(np.unwrap(path)[-1] - path[0])))
            starts.append(poses[0])
    out = {
        "avoid_first_turn_deg": round(turns[0], 3) if turns else None,
        "avoid_second_turn_deg": round(turns[1], 3) if len(turns) > 1 else None,
        "avoid_max_turn_deg": round(max(turns, key=abs), 3) if turns else None,
    }
    if centre is not None:
        cx, cy, _ = centre
        near = min((math.hypot(t.x - cx, t.y - cy) for t in starts), default=None)
        out["avoid_centre_dist_min_m"] = round(near, 6) if near is not None else None
    return out


def following_ticks(truth, status) -> list[int]:
    """Ticks follow won in state FOLLOW (with a true pose), sorted."""
    by_tick = {t.tick for t in truth}
    return sorted(
        s.tick
        for s in status
        if s.winner == "follow"
        and any(b.name == "follow" and b.state == "FOLLOW" for b in s.behaviours)
        and s.tick in by_tick
    )


def follow_side(truth, status, set_point: float = 0.5) -> dict:
    """``follow_far_share`` and ``follow_error_signed_mean_m`` over the FOLLOW ticks (None
    when there are none)."""
    clearance = {t.tick: t.clearance for t in truth}
    e = np.array([clearance[k] - set_point for k in following_ticks(truth, status)])
    if not e.size:
        return {"follow_far_share": None, "follow_error_signed_mean_m": None}
    return {
        "follow_far_share": round(float(np.mean(e > 0)), 6),
        "follow_error_signed_mean_m": round(float(np.mean(e)), 6),
    }


def follow_weave(truth, status, set_point: float = 0.5, window_m: float = WEAVE_WINDOW_M) -> dict:
    """``follow_weave_amp_m``, ``follow_weave_wavelength_m``, ``follow_weave_path_m`` (the path
    scored); None when no follow spell is longer than the window."""
    by_tick = {t.tick: t for t in truth}
    following = following_ticks(truth, status)
    residual, path, crossings = [], 0.0, 0
    for run in spells(following):
        xy = np.array([(by_tick[k].x, by_tick[k].y) for k in run])
        e = np.array([by_tick[k].clearance - set_point for k in run])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        if len(run) < 3 or s[-1] <= window_m:
            continue
        step = s[-1] / (len(run) - 1)
        n = max(3, int(round(window_m / step)) | 1)  # odd, so the average is centred
        if n >= len(run):
            continue
        slow = np.convolve(e, np.ones(n) / n, mode="valid")
        r = e[n // 2 : n // 2 + len(slow)] - slow
        residual.append(r)
        path += float(s[n // 2 + len(slow) - 1] - s[n // 2])
        crossings += int(np.sum((r[:-1] < 0) & (r[1:] >= 0)))
    if not residual:
        return {
            "follow_weave_amp_m": None,
            "follow_weave_wavelength_m": None,
            "follow_weave_path_m": 0.0,
        }
    r = np.concatenate(residual)
    return {
        "follow_weave_amp_m": round(float(math.sqrt(2.0) * np.sqrt(np.mean(r**2))), 6),
        "follow_weave_wavelength_m": round(path / crossings, 6) if crossings else None,
        "follow_weave_path_m": round(path, 3),
    }


def centre_metrics(truth, centre: tuple[float, float, float]) -> dict:
    """``centre_orbit_deg``, ``centre_inside_share``, ``centre_dist_max_m`` about ``centre``
    (x, y, r), m."""
    if not truth:
        return {}
    cx, cy, r = centre
    xy = np.array([(t.x - cx, t.y - cy) for t in truth])
    dist = np.hypot(xy[:, 0], xy[:, 1])
    step = np.diff(np.unwrap(np.arctan2(xy[:, 1], xy[:, 0])))
    inside = (dist[:-1] <= r) & (dist[1:] <= r)
    return {
        "centre_orbit_deg": round(float(np.degrees(np.sum(step[inside]))), 3),
        "centre_inside_share": round(float(np.mean(dist <= r)), 6),
        "centre_dist_max_m": round(float(dist.max()), 6),
    }


def _runs(status, name: str, states: tuple[str, ...]) -> list[tuple[list, bool]]:
    """Runs of consecutive statuses in which behaviour ``name`` was in one of ``states`` (a
    change of state starts a new run), each with whether ``name`` won all of it."""
    out: list[tuple[list, bool]] = []
    prev = None
    for s in status:
        state = next((b.state for b in s.behaviours if b.name == name), "")
        if state in states:
            if out and prev is not None and prev[0] == s.tick - 1 and prev[1] == state:
                out[-1][0].append(s)
                out[-1] = (out[-1][0], out[-1][1] and s.winner == name)
            else:
                out.append(([s], s.winner == name))
        prev = (s.tick, state)
    return out


def wander_metrics(odom, status, wander) -> dict:
    """Wander's legs and turns against the draws of ``wander``'s random source (an unused
    Wander of the run's seed and parameters); see the module docstring."""
    pose = {o.tick: o for o in odom}
    wander.initialise()  # draws the first leg, as the running behaviour did
    legs = _runs(status, "wander", ("FORWARD",))
    turns = _runs(status, "wander", ("TURN_LEFT", "TURN_RIGHT"))
    draws_d, draws_a = [wander.distance], []
    for _ in range(len(turns) + 1):
        draws_a.append(wander.draw_angle())
        draws_d.append(wander.draw_distance())
    leg_m, leg_err, turn_deg, turn_err = [], [], [], []
    parity = left = right = 0
    for k, (run, clean) in enumerate(turns):
        want = draws_a[k]
        sign = 1 if _state(run[0], "wander") == "TURN_LEFT" else -1
        left, right = left + (sign > 0), right + (sign < 0)
        parity += (sign < 0) == (want % 2 == 1)
        a, b = pose.get(run[0].tick), pose.get(run[-1].tick + 1)  # target set, reached
        if clean and a and b and len(run) >= MIN_LEG_TICKS:
            got = math.degrees(math.remainder(b.theta - a.theta, math.tau)) * sign
            turn_deg.append(got)
            turn_err.append(abs(got - want))
    for k, (run, clean) in enumerate(legs):
        a, b = pose.get(run[0].tick), pose.get(run[-1].tick + 1)  # origin set, leg done
        last = k < len(turns) and turns[k][0][0].tick == run[-1].tick + 1  # ended by a turn
        if clean and last and a and b and len(run) >= MIN_LEG_TICKS:
            got = math.hypot(b.x - a.x, b.y - a.y)
            leg_m.append(got)
            leg_err.append(abs(got - draws_d[k]))

    def stat(values, f):
        return round(float(f(values)), 6) if values else None

    return {
        "wander_turns": len(turns),
        "wander_turns_left": left,
        "wander_turns_right": right,
        "wander_parity_share": round(parity / len(turns), 6) if turns else None,
        "wander_clean_turns": len(turn_deg),
        "wander_turn_min_deg": stat(turn_deg, min),
        "wander_turn_max_deg": stat(turn_deg, max),
        "wander_turn_err_max_deg": stat(turn_err, max),
        "wander_clean_legs": len(leg_m),
        "wander_leg_min_m": stat(leg_m, min),
        "wander_leg_max_m": stat(leg_m, max),
        "wander_leg_err_max_m": stat(leg_err, max),
        "wander_drawn_angle_min_deg": min(draws_a[: len(turns)], default=None),
        "wander_drawn_angle_max_deg": max(draws_a[: len(turns)], default=None),
    }


def _state(s, name: str) -> str:
    return next((b.state for b in s.behaviours if b.name == name), "")
