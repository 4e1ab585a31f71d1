"""The dashboard's state across runs: a reset or a simulator restart (a new epoch) drops the old
run's winner, command, behaviour rows and trail (the map is the mapper's) and is recorded for
the panel; messages of another run or far in the future are ignored and counted, and never
freeze what is shown; only the simulator's streams start a run."""

from __future__ import annotations

import time

from brooks.viewer import text
from brooks.viewer.state import StackState
from conftest import clock_at, status_at, truth_at

from brooks.messages import (
    ArbiterStatus,
    Clock,
    MapLines,
    MapPoints,
    Pose,
    Sonar,
    Truth,
)

E1, E2, E3 = 11, 22, 33  # run epochs
WALL = 1_765_000_000.0  # s since 1970: when the dashboard saw the reset


def clock(tick: int, epoch: int) -> Clock:
    return clock_at(tick, epoch)


def truth(tick: int, epoch: int, x: float = 0.0) -> Truth:
    return truth_at(tick, "r0", epoch, x)


def sonar(tick: int, epoch: int) -> Sonar:
    return Sonar(robot="r0", tick=tick, t=tick * 0.1, ranges=[2.0] * 16, max_range=5.0, epoch=epoch)


def status(tick: int, epoch: int, winner: str = "follow", v: float = 0.3) -> ArbiterStatus:
    return status_at(tick, (("avoid", 70), ("follow", 60), ("wander", 50)), epoch, winner, v)


def run(s: StackState, epoch: int, ticks: range) -> None:
    """What the stack publishes for ``ticks`` of one run: sonar, truth, clock, status, map."""
    for k in ticks:
        s.apply("k", sonar(k, epoch))
        s.apply("k", truth(k, epoch, x=k * 0.01))
        s.apply("k", clock(k, epoch))
        s.apply("k", status(k, epoch))
        s.apply("k", Pose(robot="r0", tick=k, t=k * 0.1, x=0, y=0, theta=0, epoch=epoch))
        xy = [float(k), 1.0]
        s.apply("k", MapPoints(robot="r0", tick=k, t=k * 0.1, seq=k, xy=xy, epoch=epoch))


def state() -> StackState:
    """A state whose gates never see a quiet second (the monotonic clock stands still)."""
    return StackState(clock=lambda: 0.0, wall=lambda: WALL)


def test_a_reset_drops_the_stale_winner_command_rows_and_trail_and_shows_the_reset():
    s = state()
    run(s, E1, range(200))
    s.apply("k", MapLines(robot="r0", tick=199, t=19.9, lines=[0, 0, 1, 0], epoch=E1))
    before = s.snapshot()
    r = before.robots["r0"]
    assert r.status.winner == "follow" and len(r.behaviours) == 3
    assert len(r.trail) > 50 and r.n_points == 400 and r.lines
    assert before.resets == 0 and text.reset_text(before) == ""
    # the simulator resets: a new epoch from tick 0 (sensors first, then the clock)
    s.apply("k", sonar(0, E2))
    s.apply("k", truth(0, E2))
    s.apply("k", clock(0, E2))
    snap = s.snapshot()
    r = snap.robots["r0"]
    assert r.status is None and r.behaviours == {} and r.pose is None
    assert list(r.trail) == [(0.0, 0.0)]  # the new run's first sample only
    assert r.n_points == 400 and r.lines  # the mapper keeps its map over a reset; so do we
    assert text.behaviour_text(r, snap.clock) == "**r0**: waiting for the arbiter"
    assert snap.resets == 1 and snap.last_reset.epoch == E2 and snap.last_reset.tick == 0
    at = time.strftime("%H:%M:%S", time.localtime(WALL))
    assert text.reset_text(snap) == f"reset at {at}: new run (epoch {E2}), tick 0 · 1 reset seen"
    assert f"reset at {at}: new run (epoch {E2}), tick 0" in text.clock_text(snap)
    assert "**tick** 0" in text.clock_text(snap)
    # a late status and map batch of the old run change nothing
    s.apply("k", status(200, E1))
    s.apply("k", MapPoints(robot="r0", tick=200, t=20.0, seq=200, xy=[9.0, 9.0], epoch=E1))
    r = s.snapshot().robots["r0"]
    assert r.status is None and r.n_points == 400 and s.counts["old_run"] == 1
    assert s.counts["map_other_run"] == 1
    # the new run's batches go on from the mapper's numbering; a batch 0 would start over
    s.apply("k", MapPoints(robot="r0", tick=1, t=0.1, seq=200, xy=[5.0, 5.0], epoch=E2))
    assert s.snapshot().robots["r0"].n_points == 402
    s.apply("k", MapPoints(robot="r0", tick=2, t=0.2, seq=0, xy=[6.0, 6.0], epoch=E2))
    r = s.snapshot().robots["r0"]
    assert r.points[: r.n_points] == [6.0, 6.0] and r.map_epoch > before.robots["r0"].map_epoch
    # the new run's arbiter is shown at once
    s.apply("k", status(0, E2, winner="avoid", v=0.0))
    r = s.snapshot().robots["r0"]
    assert r.status.winner == "avoid" and r.status.cmd.v == 0.0 and len(r.behaviours) == 3
    assert "winner: avoid" in text.behaviour_text(r, s.snapshot().clock)


def test_each_reset_and_a_simulator_restart_are_counted():
    s = state()
    run(s, E1, range(100))
    run(s, E2, range(60))  # reset
    run(s, E3, range(5))  # the simulator restarted: its new epoch starts at tick 0 too
    snap = s.snapshot()
    assert snap.resets == 2 and snap.last_reset.epoch == E3
    assert "2 resets seen" in text.reset_text(snap)
    r = snap.robots["r0"]
    assert r.status.tick == 4 and r.status.epoch == E3 and r.n_points == 10  # each run from 0


def test_far_future_ticks_are_ignored_and_freeze_nothing():
    s = state()
    run(s, E1, range(100))
    for msg in (
        clock(2**52, E1),
        truth(2**52, E1, x=50.0),
        sonar(2**52, E1),
        status(2**52, E1, winner="wander"),
    ):
        s.apply("k", msg)
    snap = s.snapshot()
    assert snap.clock.tick == 99 and snap.robots["r0"].truth.tick == 99
    assert snap.robots["r0"].status.winner == "follow"
    assert s.counts["far_ahead"] == 4
    run(s, E1, range(100, 103))  # the live run goes on being shown
    snap = s.snapshot()
    r = snap.robots["r0"]
    assert snap.clock.tick == 102 and r.truth.tick == 102 and r.status.tick == 102
    assert r.sonar.tick == 102 and r.pose.tick == 102 and r.n_points == 206
    assert "ignored: 4 far ahead" in text.clock_text(snap)


def test_a_foreign_epoch_well_into_its_run_is_ignored():
    s = state()
    run(s, E1, range(100))
    for msg in (clock(5000, E3), truth(5000, E3, x=9.0), status(5000, E3, winner="wander")):
        s.apply("k", msg)
    snap = s.snapshot()
    assert snap.resets == 0 and snap.clock.epoch == E1
    assert snap.robots["r0"].truth.x == 0.99 and snap.robots["r0"].status.winner == "follow"
    assert s.counts["old_run"] == 3
    assert "3 old run" in text.clock_text(snap)


def test_after_a_quiet_second_a_running_simulation_is_found_again():
    now = [0.0]
    s = StackState(clock=lambda: now[0], wall=lambda: WALL)
    run(s, E1, range(100))
    now[0] = 5.0  # the dashboard was stopped (SIGSTOP) while the sim reset and ran on
    run(s, E2, range(3000, 3002))
    snap = s.snapshot()
    assert snap.clock.epoch == E2 and snap.clock.tick == 3001 and snap.resets == 1
    assert snap.robots["r0"].status.tick == 3001


def test_a_status_or_pose_cannot_start_a_run_the_simulator_has_not():
    s = state()
    s.apply("k", status(1, E1))  # before any sensor message: no run to belong to
    assert s.snapshot().robots["r0"].status is None and s.counts["before_run"] == 1
    run(s, E1, range(100))
    s.apply("k", status(10, 0, winner="wander"))  # an arbiter that does not copy the epoch
    s.apply("k", Pose(robot="r0", tick=10, t=1.0, x=5, y=5, theta=0, epoch=E2))
    s.apply("k", status(99 + 51, E1, winner="wander"))  # the run's epoch, too far ahead
    r = s.snapshot().robots["r0"]
    assert r.status.winner == "follow" and r.status.tick == 99 and r.pose.x == 0
    assert r.truth.epoch == E1 and len(r.trail) > 1  # the run was not flipped
    assert s.counts["old_run"] == 2 and s.counts["far_ahead"] == 1
