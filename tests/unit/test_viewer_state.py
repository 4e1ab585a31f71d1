"""StackState: latest data per robot, sampling, map catch-up from snapshots, vanished rows."""

from __future__ import annotations

import math

from brooks.viewer import state as st
from conftest import status_at, truth_at

from brooks import edges
from brooks.messages import (
    MapPoints,
    MapSnapshot,
    RobotInfo,
    Sonar,
    Truth,
)
from brooks.robots import PEOPLEBOT


def truth(tick: int, x: float = 0.0, clearance: float = 1.0) -> Truth:
    return truth_at(tick, "r0", 0, x, clearance)


def points(seq: int, n: int = 2) -> MapPoints:
    return MapPoints(robot="r0", tick=seq, t=seq * 0.1, seq=seq, xy=[float(seq)] * (2 * n))


def info() -> RobotInfo:
    return PEOPLEBOT.info("r0")


def test_trail_and_plot_are_sampled_every_sample_dt_of_sim_time():
    s = st.StackState()
    for k in range(100):  # 10 s of sim time at dt 0.1
        s.apply("k", truth(k, x=k * 0.01))
    r = s.snapshot().robots["r0"]
    assert r.truth.tick == 99  # always the newest
    # one sample per SAMPLE_DT (0.2 s): 50 samples, not 100
    assert len(r.trail) == 50
    assert len(r.plot) == 50


def test_plot_keeps_only_the_last_minute():
    s = st.StackState()
    for k in range(0, 1500, 2):  # 150 s of sim time
        s.apply("k", truth(k))
    r = s.snapshot().robots["r0"]
    span = r.plot[-1][0] - r.plot[0][0]
    assert span <= st.PLOT_WINDOW
    assert span > st.PLOT_WINDOW - 1.0


def sweep(ranges: list[float]) -> Sonar:
    return Sonar(robot="r0", tick=0, t=0, ranges=ranges, max_range=5.0)


def test_follow_error_is_the_edges_definition_and_nan_without_an_edge():
    i = info()
    ranges = [5.0] * 16
    assert math.isnan(st.follow_error(sweep(ranges), i))  # no echo at all
    ranges[0] = 1.0  # transducer 0 at (0.069, 0.136) m looks left (90 degrees)
    body = math.hypot(0.069, 0.136 + 1.0) - i.radius  # echo's distance from the body, m
    err = st.follow_error(sweep(ranges), i)
    assert math.isclose(err, edges.follow_error(body), abs_tol=1e-3)
    assert math.isclose(err, body - edges.SET_POINT, abs_tol=1e-3)
    assert math.isnan(st.follow_error(sweep(ranges), None))  # no transducer poses, no radius
    ranges[0] = 1.5  # 1.3 m from the body: beyond DETECT
    assert math.isnan(st.follow_error(sweep(ranges), i))
    ranges = [5.0] * 16
    ranges[11] = 0.3  # straight back (-170 degrees): outside the edge span
    assert math.isnan(st.follow_error(sweep(ranges), i))
    ranges[3] = 0.3  # ahead (10 degrees): within the span, an edge like any other
    assert st.follow_error(sweep(ranges), i) < 0


def test_late_joiner_holds_batches_until_the_snapshot_then_appends_newer_ones():
    s = st.StackState()
    s.apply("k", points(5))  # joined late: batch 5 before any snapshot
    s.apply("k", points(6))
    assert s.snapshot().robots["r0"].n_points == 0
    s.apply("k", MapSnapshot(robot="r0", tick=5, seq=5, xy=[9.0] * 12, lines=[0, 0, 1, 1]))
    r = s.snapshot().robots["r0"]
    assert r.map_seq == 6
    assert r.points[: r.n_points] == [9.0] * 12 + [6.0] * 4  # snapshot, then batch 6 only
    assert r.lines == [0, 0, 1, 1]
    assert not r.needs_snapshot


def test_batches_from_the_start_need_no_snapshot_and_a_gap_asks_for_one():
    s = st.StackState()
    for seq in range(3):
        s.apply("k", points(seq))
    r = s.snapshot().robots["r0"]
    assert r.n_points == 12 and not r.needs_snapshot
    s.apply("k", points(5))  # 3 and 4 lost
    r = s.snapshot().robots["r0"]
    assert r.needs_snapshot and r.n_points == 12
    assert s.counts["map_gap"] == 1


def test_behaviour_missing_from_status_is_marked_dead():
    s = st.StackState()

    def status(names):
        return status_at(1, names, winner=names[0][0], v=0.1)

    s.apply("k", truth(1))  # the run the statuses belong to
    s.apply("k", status([("avoid", 70), ("wander", 50)]))
    s.apply("k", status([("avoid", 70)]))
    b = s.snapshot().robots["r0"].behaviours
    assert b["avoid"]["alive"] and not b["wander"]["alive"]
