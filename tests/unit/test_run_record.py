"""``brooks run``'s honest parts, called directly: scenario events, the recorder's run steps
across resets, the control counters, the faults and what the scenario's events excuse."""

from __future__ import annotations

import threading
import time

import pytest

from brooks.codec import encode
from brooks.launch.events import Fired, excuses, swapped_in, token_name
from brooks.launch.metrics import (
    Excuses,
    run_metrics,
    settle_faults,
    status_faults,
    summary_lines,
)
from brooks.launch.recorder import TRACE_COLUMNS, Recorder, trace_rows, write_trace
from brooks.launch.scenario import Event, ScenarioError, load_scenario, parse_events
from brooks.launch.tablewatch import TableWatch
from brooks.messages import ArbiterStatus, BehaviourStatus, Command, Odom, ServiceInfo, Truth
from brooks.runplot import read_trace


# scenario events ------------------------------------------------------------------------------
def test_events_parse_sorted_and_checked(tmp_path):
    path = tmp_path / "ev.toml"
    path.write_text(
        "ticks = 1000\n"
        "[[events]]\ntick = 400\nop = 'swap'\nname = 'wander'\nimpl = 'cruise'\n"
        "[[events]]\ntick = 200\nop = 'kill'\nname = 'follow'\n"
        "[[events]]\ntick = 400\nop = 'reset'\n"
        "[[events]]\ntick = 600\nop = 'pause'\nseconds = 0.5\n"
        "[[events]]\ntick = 700\nop = 'sigstop'\nname = 'follow'\n"
    )
    sc = load_scenario(path)
    assert [(e.tick, e.op) for e in sc.events] == [
        (200, "kill"),
        (400, "swap"),  # same tick: file order kept
        (400, "reset"),
        (600, "pause"),
        (700, "sigstop"),
    ]
    assert sc.events[1] == Event(400, "swap", "wander", "cruise")
    assert sc.events[3].seconds == 0.5
    assert [e.scheduled for e in sc.events] == [True, True, True, True, False]


@pytest.mark.parametrize(
    "entry, message",
    [
        ({"tick": 10, "op": "explode", "name": "x"}, "op: one of"),
        ({"tick": -1, "op": "kill", "name": "follow"}, "tick"),
        ({"tick": 1.5, "op": "kill", "name": "follow"}, "tick"),
        ({"tick": 10, "op": "kill"}, "name"),
        ({"tick": 10, "op": "kill", "name": "../../etc"}, "name"),
        ({"tick": 10, "op": "kill", "name": "a" * 65}, "name"),
        ({"tick": 10, "op": "swap", "name": "wander"}, "impl"),
        ({"tick": 10, "op": "kill", "name": "follow", "impl": "cruise"}, "no impl"),
        ({"tick": 10, "op": "reset", "name": "sim"}, "no name"),
        ({"tick": 10, "op": "kill", "name": "sim"}, "restart"),
        ({"tick": 10, "op": "kill", "name": "follow", "seconds": 2}, "only pause"),
        ({"tick": 10, "op": "pause", "seconds": -1}, "seconds"),
        ({"tick": 10, "op": "kill", "name": "follow", "when": 3}, "unknown keys"),
    ],
)
def test_bad_events_are_refused_with_a_reason(entry, message):
    with pytest.raises(ScenarioError, match=message):
        parse_events([entry])


def test_an_event_after_the_run_is_refused(tmp_path):
    path = tmp_path / "late.toml"
    path.write_text("ticks = 100\n[[events]]\ntick = 100\nop = 'reset'\n")
    with pytest.raises(ScenarioError, match="before the run's end"):
        load_scenario(path)


def test_service_and_token_names():
    assert token_name("follow", "behaviour") == "follow.r0"
    assert token_name("follow.r1", "behaviour") == "follow.r1"
    assert token_name("arbiter", "arbiter") == "arbiter.r0"
    assert token_name("sim", "sim") == "sim"
    assert swapped_in("wander", "cruise") == "cruise"
    assert swapped_in("wander.r2", "cruise") == "cruise.r2"


# the recorder ---------------------------------------------------------------------------------
class _Session:
    def declare_subscriber(self, key, handler):
        return self

    def undeclare(self):
        pass


class _Keys:
    def truth(self, r):
        return f"{r}/truth"

    def odom(self, r):
        return f"{r}/odom"

    def arbiter_status(self, r):
        return f"{r}/arbiter/status"


class _Sample:
    def __init__(self, msg):
        self.payload = self
        self._data = encode(msg)

    def to_bytes(self):
        return self._data


def _truth(tick, epoch, robot="r0", x=0.0):
    return Truth(robot, tick, tick * 0.1, x, 0.0, 0.0, 0.1, 0.0, 1.0, False, epoch=epoch)


def _status(tick, epoch=0, robot="r0", winner="follow", late=(), missing=()):
    rows = [
        BehaviourStatus(n, 50, "", True, n not in late, n == winner, False)
        for n in ("avoid", "follow")
    ]
    cmd = Command(robot, tick, tick * 0.1, 0.0, epoch=epoch)
    return ArbiterStatus(robot, tick, tick * 0.1, winner, rows, cmd, epoch, list(missing))


def _recorder(ticks, robots=("r0",)):
    rec = Recorder(_Session(), _Keys(), list(robots), ticks)
    rec.arm()
    return rec


def test_run_steps_go_on_across_resets():
    """Epoch 7 ticks 0..4, a reset (epoch 9) ticks 0..3, a restarted sim (epoch 5) 0..2:
    run steps 0..11; a status of the old epoch arriving after the reset lands in the old one."""
    rec = _recorder(ticks=11)
    seen = rec.watch(6)
    for epoch, n in ((7, 5), (9, 4), (5, 3)):
        for k in range(n):
            rec._on_truth(_Sample(_truth(k, epoch)))
            if (epoch, k) != (7, 4):
                rec._keeper(ArbiterStatus)(_Sample(_status(k, epoch)))
            if (epoch, k) == (9, 0):  # epoch 7's last status, late, after the reset
                rec._keeper(ArbiterStatus)(_Sample(_status(4, 7, winner="avoid")))
    rec._keeper(ArbiterStatus)(_Sample(_status(1, 9)))  # a duplicate
    rec._keeper(ArbiterStatus)(_Sample(_status(1, 123)))  # an epoch never run
    assert rec.done.is_set() and seen.is_set() and rec.step == 11
    assert [(s.epoch, s.first, s.last, s.base) for s in rec.segments] == [
        (7, 0, 4, 0),
        (9, 0, 3, 5),
        (5, 0, 2, 9),
    ]
    rec.finish()
    assert sorted(k for _, k in rec.truth) == list(range(12))
    assert sorted(k for _, k in rec.status) == list(range(12))
    assert rec.status[("r0", 4)].winner == "avoid" and rec.status[("r0", 4)].epoch == 7
    assert rec.status[("r0", 6)].epoch == 9 and rec.truth[("r0", 6)].epoch == 9
    assert rec.duplicates == 1 and rec.unplaced == 1


def test_a_sim_without_epochs_is_cut_where_the_tick_goes_back():
    rec = _recorder(ticks=20)
    for k in list(range(6)) + list(range(4)):
        rec._on_truth(_Sample(_truth(k, 0)))
    assert rec.step == 9 and len(rec.segments) == 2


def test_truth_of_an_ended_epoch_is_not_recorded_again():
    rec = _recorder(ticks=20)
    for epoch, tick in ((3, 0), (3, 1), (4, 0), (3, 2), (4, 1)):
        rec._on_truth(_Sample(_truth(tick, epoch)))
    assert rec.step == 3 and len(rec.segments) == 2


def _odom(tick, epoch=0, robot="r0"):
    return Odom(robot, tick, tick * 0.1, tick * 0.01, 0.5, 0.25, 0.1, 0.0, 0, 0, False, epoch)


def test_settle_waits_for_the_status_of_every_recorded_tick():
    """The flake: the run's last Truth is in while the statuses of ticks 8 and 9 are still on
    their way (they leave the arbiter after the command that let the sim step). ``settle``
    waits for them (they come 0.3 s late here), so every tick has its status."""
    rec = _recorder(ticks=9)
    keep = rec._keeper(ArbiterStatus)
    for k in range(10):
        rec._on_truth(_Sample(_truth(k, 1)))
        if k < 8:
            keep(_Sample(_status(k, 1)))
    assert rec.done.is_set() and rec.pending() == [("r0", 8), ("r0", 9)]
    late = threading.Timer(0.3, lambda: [keep(_Sample(_status(k, 1))) for k in (8, 9)])
    late.start()
    t0 = time.monotonic()
    assert rec.settle(timeout=5.0, quiet=2.0) == []
    assert 0.25 < time.monotonic() - t0 < 1.5
    rec.finish()
    assert sorted(k for _, k in rec.status) == list(range(10))


def test_a_status_that_never_comes_is_waited_for_a_bounded_time_and_said():
    """An arbiter that stopped after tick 6: settle gives up once nothing came for ``quiet``
    s; the tail 7-9 is a fault line of its own (the gap at 3 is status_faults')."""
    rec = _recorder(ticks=9)
    for k in range(10):
        rec._on_truth(_Sample(_truth(k, 1)))
        if k <= 6 and k != 3:
            rec._keeper(ArbiterStatus)(_Sample(_status(k, 1)))
    t0 = time.monotonic()
    missing = rec.settle(timeout=5.0, quiet=0.3)
    assert 0.25 < time.monotonic() - t0 < 1.5
    assert missing == [("r0", 3), ("r0", 7), ("r0", 8), ("r0", 9)]
    assert settle_faults(missing, 9, rec.settle_s) == [
        (7, "recorder", "got no arbiter status of ticks 7-9 of r0 in 0.3 s after the run's end")
    ]
    assert settle_faults([("r0", 3)], 9, 0.3) == []  # only a gap, not the tail


def test_a_gap_before_the_last_status_is_not_waited_for():
    """Statuses arrive in order: with the last tick's in, the gap at 3 will not fill."""
    rec = _recorder(ticks=9)
    for k in range(10):
        rec._on_truth(_Sample(_truth(k, 1)))
        if k != 3:
            rec._keeper(ArbiterStatus)(_Sample(_status(k, 1)))
    t0 = time.monotonic()
    assert rec.settle(timeout=5.0, quiet=2.0) == [("r0", 3)]
    assert time.monotonic() - t0 < 0.5


def test_the_trace_joins_truth_odometry_and_status_and_reads_back(tmp_path):
    rec = _recorder(ticks=2)
    for k in range(3):
        rec._on_truth(_Sample(_truth(k, 1, x=0.1 * k)))
        rec._keeper(Odom)(_Sample(_odom(k, 1)))
        if k != 1:  # tick 1 had no command
            rec._keeper(ArbiterStatus)(_Sample(_status(k, 1, winner="avoid" if k else "follow")))
    rec.settle(timeout=0.5, quiet=0.1)
    rec.finish()
    columns, rows = trace_rows(rec)
    assert columns == list(TRACE_COLUMNS) + [
        "avoid.state", "avoid.answered", "follow.state", "follow.answered"
    ]  # fmt: skip
    write_trace(tmp_path / "trace.csv", columns, rows)
    lines = (tmp_path / "trace.csv").read_text().splitlines()
    assert lines[0].startswith("tick,robot,x,y,theta,clearance,collided,odom_x,odom_y,")
    assert lines[1] == "0,r0,0.0,0.0,0.0,1.0,0,0.0,0.5,0.25,follow,0.0,,,,,1,,1"
    assert lines[2] == "1,r0,0.1,0.0,0.0,1.0,0,0.01,0.5,0.25" + "," * 9  # no status: empty
    assert lines[3].split(",")[10] == "avoid"
    back = read_trace(tmp_path / "trace.csv")
    assert [(r["tick"], r["x"], r["winner"]) for r in back] == [
        (0, 0.0, "follow"),
        (1, 0.1, ""),
        (2, 0.2, "avoid"),
    ]


def test_the_summary_says_length_clearance_share_and_checks():
    m = {
        "ticks": 300,
        "sim_time_s": 30.0,
        "wall_time_s": 5.2,
        "ticks_recorded": 301,
        "distance_m": 12.345,
        "min_clearance_m": 0.2345,
        "collision_ticks": 0,
        "behaviour_share": {"avoid": 0.1, "follow": 0.9, "none": 0.0},
        "map_points": 500,
        "map_line_coverage": 0.81,
        "map_line_false_frac": 0.05,
        "checks": [{"ok": True}, {"ok": False}],
    }
    assert summary_lines(m) == [
        "run: 300 ticks (30.0 s simulated, 5.2 s wall), 301 recorded",
        "path: 12.35 m, least clearance 0.234 m, 0 collision ticks",
        "won: follow 90.0%, avoid 10.0%",
        "map: 500 points, line coverage 0.81, false line share 0.05",
        "checks: 1 of 2 held",
    ]


# control counters and faults -------------------------------------------------------------------
def test_counters_and_the_share_of_none_count_uncommanded_ticks():
    truth = [_truth(k, 1) for k in range(10)]
    status = [_status(k) for k in range(10) if k not in (3, 4, 5)]
    status[0] = _status(0, late=("avoid",))
    status[1] = _status(1, missing=("avoid",), winner="")
    m = run_metrics(truth, [], status, ticks=9, dt=0.1, wall_time_s=1.0)
    assert m["ticks_without_command"] == 3
    assert m["ticks_missing_required"] == 1
    assert m["ticks_late"] == 1
    assert m["behaviour_share"]["none"] == pytest.approx(0.4)  # 3 without status + 1 no winner
    assert m["behaviour_share"]["follow"] == pytest.approx(0.6)


def test_a_clean_record_has_no_fault_and_zero_counters():
    truth = [_truth(k, 1) for k in range(5)]
    status = [_status(k) for k in range(5)]
    m = run_metrics(truth, [], status, ticks=4, dt=0.1, wall_time_s=1.0)
    assert (m["ticks_without_command"], m["ticks_missing_required"], m["ticks_late"]) == (0, 0, 0)
    assert status_faults(status, ["r0"], 4) == []


def test_faults_name_the_service_the_tick_and_the_count():
    status = [_status(k, late=("follow",) if k in (5, 6) else ()) for k in range(20) if k != 9]
    status[2] = _status(2, missing=("avoid",))
    faults = status_faults(status, ["r0"], 19)
    assert faults == [
        (2, "avoid", "was missing (required: the robot stopped)"),
        (5, "follow", "missed the arbiter's deadline (live, no desire) (2 ticks)"),
        (9, "arbiter", "gave no command"),
    ]


def test_scheduled_events_excuse_a_bounded_window_and_a_stopped_service():
    fired = [
        Fired(Event(10, "kill", "avoid"), fired=11, done=11, ok=True),
        Fired(Event(20, "start", "avoid"), fired=22, done=23, ok=True),
        Fired(Event(30, "reset"), fired=31, done=32, ok=True),
        Fired(Event(40, "sigstop", "follow"), fired=41, done=41, ok=True),  # a fault: no excuse
    ]
    ex = excuses(fired, ticks=100)
    assert (10, 13) in ex.windows and (30, 34) in ex.windows and len(ex.windows) == 3
    assert ex.down == {"avoid": [(11, 25)]}
    status = [
        _status(k, missing=("avoid",) if 11 <= k <= 25 else (), late=("follow",) if k > 41 else ())
        for k in range(60)
        if k not in (31, 35)
    ]
    faults = status_faults(status, ["r0"], 59, ex)
    assert faults == [
        (35, "arbiter", "gave no command"),  # 3 ticks after the reset's window: a fault
        (42, "follow", "missed the arbiter's deadline (live, no desire) (18 ticks)"),
    ]
    assert Excuses().excused(5) is False


def _row(name, state="running", restarts=0, kind="behaviour"):
    return ServiceInfo(name, kind, name, 100, state, restarts, 1.0)


class _Sup:
    def __init__(self, rows):
        self.rows = rows

    def table(self):
        return list(self.rows)


class _Rec:
    def __init__(self):
        self.step = 50


def test_the_table_watch_reports_what_the_scenario_did_not_ask_for():
    sup = _Sup([_row("sim", kind="sim"), _row("avoid"), _row("follow"), _row("wander")])
    rec = _Rec()
    watch = TableWatch(sup, rec)
    watch.poll()
    assert watch.faults == {}
    watch.expect("wander", "stopped")  # a scheduled kill
    sup.rows = [
        _row("sim", kind="sim"),
        _row("avoid", restarts=1),
        _row("follow", "stalled"),
        _row("wander", "stopped"),
    ]
    watch.poll()
    rec.step = 60
    watch.poll()
    assert watch.restarts_seen() == 1
    assert watch.lines() == [
        (50, "avoid", "was restarted by the supervisor"),
        (50, "follow", "stalled (its process is stopped by a signal) (seen to tick 60)"),
    ]
    sup.rows = sup.rows[:2]  # follow and wander leave the table; only follow is a fault
    watch.poll()
    assert (60, "follow", "left the service table, not by the scenario") in watch.lines()
    assert not any(s == "wander" for _, s, _ in watch.lines())
