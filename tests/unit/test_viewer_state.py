"""StackState: latest data per robot, sampling, map catch-up from snapshots, vanished rows."""

from __future__ import annotations

import math

import pytest
from brooks.viewer import state as st
from conftest import status_at, truth_at

from brooks.messages import (
    MapPoints,
    MapSnapshot,
    Metric,
    RobotInfo,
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


def reporting(tick: int, error=None, nearest=None, answered=True):
    """r0's status for ``tick``: follow and avoid rows reporting what is given."""
    status = status_at(tick, [("avoid", 70), ("follow", 60)])
    for row, name, value in (
        (status.behaviours[0], "nearest_m", nearest),
        (status.behaviours[1], "error_m", error),
    ):
        row.answered = answered
        row.report = [] if value is None else [Metric(name, value)]
    return status


def test_plots_show_what_follow_and_avoid_reported_and_gaps_where_they_did_not():
    s = st.StackState()
    s.apply("k", truth(0, clearance=0.9))  # no status yet: gaps
    s.apply("k", reporting(1, error=-0.07, nearest=0.42))
    s.apply("k", truth(2, clearance=0.8))
    s.apply("k", reporting(3, error=None, nearest=0.4))  # follow IDLE: no error this tick
    s.apply("k", truth(4, clearance=0.7))
    s.apply("k", reporting(5, answered=False))  # neither answered in time
    s.apply("k", truth(6))
    s.apply("k", truth(12))  # the arbiter silent for 0.7 s (> REPORT_AGE): gaps
    s.apply("k", reporting(13, error=0.05, nearest=0.3))
    s.apply("k", truth(14, clearance=0.6))
    rows = list(s.snapshot().robots["r0"].plot)
    nan = math.nan
    want = [
        (0.0, nan, nan, 0.9),
        (0.2, -0.07, 0.42, 0.8),
        (0.4, nan, 0.4, 0.7),
        (0.6, nan, nan, 1.0),
        (1.2, nan, nan, 1.0),
        (1.4, 0.05, 0.3, 0.6),
    ]
    assert len(rows) == len(want)
    for got, exp in zip(rows, want, strict=True):
        assert got == pytest.approx(exp, nan_ok=True)


def test_reported_reads_one_behaviours_number_by_name():
    status = reporting(3, error=0.1, nearest=0.5)
    assert st.reported(status, "follow", "error_m") == 0.1
    assert st.reported(status, "avoid", "nearest_m") == 0.5
    assert math.isnan(st.reported(status, "avoid", "error_m"))  # not its number
    assert math.isnan(st.reported(status, "wander", "error_m"))  # no such row
    assert math.isnan(st.reported(None, "follow", "error_m"))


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
