"""The panel tells the truth (issue 15): services that no longer exist leave the behaviour
table, a new run clears winner and command at once, old values say how old they are, a long
state keeps the table readable, and the command and speed are labelled with their units."""

from __future__ import annotations

import re

import viser
from brooks.viewer import panel, text
from brooks.viewer.scene import Scene
from brooks.viewer.state import REMOVED_S, StackState
from conftest import clock_at, status_at, truth_at

from brooks.messages import (
    ArbiterStatus,
    BehaviourStatus,
    Clock,
    Command,
    ServiceInfo,
    SupervisorReply,
    Truth,
)

E1, E2 = 11, 22


def status(tick: int, rows, epoch: int = E1, winner: str = "avoid", **cmd) -> ArbiterStatus:
    """r0's status at ``tick``: ``rows`` are (name, priority, alive, state)."""
    behaviours = [
        BehaviourStatus(
            name=n, priority=p, state=s, alive=a, answered=a, active=a, suppressed=False
        )
        for n, p, a, s in rows
    ]
    command = Command(robot="r0", tick=tick, t=tick * 0.1, v=cmd.pop("v", 0.2), **cmd)
    return ArbiterStatus(
        robot="r0",
        tick=tick,
        t=tick * 0.1,
        winner=winner,
        behaviours=behaviours,
        cmd=command,
        epoch=epoch,
    )


def table(**states: str) -> SupervisorReply:
    """Host h's supervisor table: a behaviour service per name, in the given state."""
    rows = [ServiceInfo(n, "behaviour", n, 1, st, 0, 1.0, "h") for n, st in states.items()]
    return SupervisorReply(ok=True, services=rows, host="h")


def feed(s: StackState, tick: int, rows, epoch: int = E1, **cmd) -> None:
    """One tick of the stack: truth, clock and status."""
    s.apply("k", truth_at(tick, "r0", epoch))
    s.apply("k", clock_at(tick, epoch))
    s.apply("k", status(tick, rows, epoch, **cmd))


def table_rows(shown: str) -> dict[str, str]:
    """Behaviour name -> its table line (markup of the name and grey spans taken off)."""
    out = {}
    for line in shown.splitlines():
        if line.startswith("| ") and not line.startswith("| behaviour"):
            plain = re.sub(r"<[^>]+>|\*\*", "", line)
            out[plain.split("|")[1].strip()] = line
    return out


def test_a_swapped_out_behaviour_is_greyed_removed_then_leaves_but_a_killed_one_stays_dead():
    now = [100.0]
    s = StackState(clock=lambda: now[0])
    three = [("avoid", 70, True, "S"), ("follow", 60, True, "S"), ("wander", 50, True, "S")]
    s.apply("ns/services/h", table(avoid="running", follow="running", wander="running"))
    feed(s, 1, three)
    snap = s.snapshot()
    rows = table_rows(text.behaviour_text(snap.robots["r0"], snap.clock, snap.now))
    assert set(rows) == {"avoid", "follow", "wander"} and "alive" in rows["wander"]
    # wander killed (its service stays, stopped); follow swapped for cruise (its service gone)
    s.apply("ns/services/h", table(avoid="running", cruise="running", wander="stopped"))
    dead = [("avoid", 70, True, "S"), ("follow", 60, False, "S"), ("wander", 50, False, "S")]
    now[0] += 0.1
    feed(s, 2, dead + [("cruise", 60, True, "S")])
    snap = s.snapshot()
    r = snap.robots["r0"]
    rows = table_rows(text.behaviour_text(r, snap.clock, snap.now))
    assert "| dead (stopped) |" in rows["wander"] and "span" not in rows["wander"]
    assert "removed" in rows["follow"] and 'style="color:#999"' in rows["follow"]
    assert rows["follow"].count("<span") == 4  # every cell greyed
    assert panel.control_names(r, snap) == ["avoid", "cruise", "wander"]  # no button for it
    # REMOVED_S later the arbiter still lists follow as dead: hidden, not shown again
    now[0] += REMOVED_S + 0.5
    feed(s, 3, dead + [("cruise", 60, True, "S")])
    snap = s.snapshot()
    rows = table_rows(text.behaviour_text(snap.robots["r0"], snap.clock, snap.now))
    assert set(rows) == {"avoid", "cruise", "wander"}
    assert "dead (stopped)" in rows["wander"]  # a killed service still exists: kept
    # the arbiter forgets follow: the row itself goes from the state
    without = [("avoid", 70, True, "S"), ("wander", 50, False, "S"), ("cruise", 60, True, "S")]
    feed(s, 4, without)
    assert "follow" not in s.snapshot().robots["r0"].behaviours
    # started again: back as alive at once
    feed(s, 5, without + [("follow", 55, True, "S")])
    s.apply("ns/services/h", table(avoid="running", cruise="running", follow="running"))
    snap = s.snapshot()
    rows = table_rows(text.behaviour_text(snap.robots["r0"], snap.clock, snap.now))
    assert "| alive |" in rows["follow"]
    assert "removed" in rows["wander"]  # its service is gone from the table now


def test_without_a_supervisor_a_row_the_arbiter_stops_listing_is_removed_then_leaves():
    now = [0.0]
    s = StackState(clock=lambda: now[0])
    feed(s, 1, [("avoid", 70, True, "S"), ("user", 40, True, "S")])
    now[0] = 1.0
    feed(s, 2, [("avoid", 70, True, "S"), ("user", 40, False, "S")])
    snap = s.snapshot()
    assert "| dead |" in table_rows(text.behaviour_text(snap.robots["r0"], None, snap.now))["user"]
    now[0] = 2.0
    feed(s, 3, [("avoid", 70, True, "S")])  # the arbiter forgot it
    snap = s.snapshot()
    assert "removed" in table_rows(text.behaviour_text(snap.robots["r0"], None, snap.now))["user"]
    now[0] = 2.0 + REMOVED_S + 0.1
    snap = s.snapshot()  # nothing new arrived: the text alone hides it by its age
    assert "user" not in table_rows(text.behaviour_text(snap.robots["r0"], None, snap.now))
    feed(s, 4, [("avoid", 70, True, "S")])
    assert set(s.snapshot().robots["r0"].behaviours) == {"avoid"}


def test_a_new_epoch_on_the_clock_clears_winner_and_command_at_once():
    s = StackState(clock=lambda: 0.0)
    for k in range(100):
        feed(s, k, [("avoid", 70, True, "S")], epoch=E1)
    assert s.snapshot().robots["r0"].status.tick == 99
    s.apply("k", clock_at(0, E2))  # the reset's first Clock, before any Truth of the new run
    snap = s.snapshot()
    r = snap.robots["r0"]
    assert r.status is None and r.truth is None and r.behaviours == {}
    assert text.behaviour_text(r, snap.clock, snap.now) == "**r0**: waiting for the arbiter"
    s.apply("k", status(100, [("avoid", 70, True, "S")], E1))  # a late one of the old run
    assert s.snapshot().robots["r0"].status is None and s.counts["old_run"] >= 1
    s.apply("k", status(0, [("avoid", 70, True, "S")], E2, winner="follow"))
    assert s.snapshot().robots["r0"].status.winner == "follow"  # the new run's, at once


def test_winner_command_and_speed_older_than_a_second_say_how_old():
    now = [50.0]
    s = StackState(clock=lambda: now[0])
    feed(s, 1, [("avoid", 70, True, "S")])
    now[0] = 50.9
    snap = s.snapshot()
    shown = text.behaviour_text(snap.robots["r0"], snap.clock, snap.now)
    assert "stale" not in shown
    now[0] = 53.2
    snap = s.snapshot()
    lines = text.behaviour_text(snap.robots["r0"], snap.clock, snap.now).splitlines()
    winner, command, robot = lines[0], lines[1], lines[2]
    assert winner.startswith("**winner: avoid** · tick 1 · **stale 3.2 s**"), winner
    assert command.startswith("**command**") and "**stale 3.2 s**" in command, command
    assert robot.startswith("**robot**") and "**stale 3.2 s**" in robot, robot
    paused = Clock(tick=1, t=0.1, mode="realtime", speed=1.0, paused=True, epoch=E1)
    assert "stale 3.2 s** (sim paused)" in text.behaviour_text(snap.robots["r0"], paused, 53.2)
    s.apply("k", status(2, [("avoid", 70, True, "S")]))  # a fresh status: not stale any more
    snap = s.snapshot()
    assert (
        "stale" not in text.behaviour_text(snap.robots["r0"], snap.clock, snap.now).split("\n")[0]
    )


def test_a_60_character_state_keeps_the_table_readable_and_is_shown_in_full_below_it():
    long_state = "FOLLOWING_THE_LEFT_WALL_AT_HALF_A_METRE_WHILE_AVOIDING_DOORS"
    assert len(long_state) == 60
    s = StackState(clock=lambda: 0.0)
    rows = [("avoid", 70, True, "CLEAR"), ("follow", 60, True, long_state)]
    feed(s, 1, rows)
    snap = s.snapshot()
    shown = text.behaviour_text(snap.robots["r0"], snap.clock, snap.now)
    table = [line for line in shown.splitlines() if line.startswith("| ")]
    assert len(table) == 3 and all(line.replace("\\|", "").count("|") == 5 for line in table)
    cells = [c.strip() for c in table_rows(shown)["follow"].split("|")[1:-1]]
    assert len(cells) == 4 and cells[-1] == "alive"  # the status column is still there
    state_cell = cells[2].replace("\\", "")
    assert state_cell == long_state[: text.STATE_CELL - 1] + "…", state_cell
    assert max(len(line) for line in table) < 60  # no cell can push the table wide
    assert long_state.replace("_", "\\_") in shown  # in full under the table
    assert "**in full** (name: state):" in shown


def test_labels_say_heading_change_or_turn_rate_and_the_robots_speed_in_si_units():
    s = StackState(clock=lambda: 0.0)
    s.apply(
        "k",
        Truth(
            robot="r0",
            tick=1,
            t=0.1,
            x=0,
            y=0,
            theta=0,
            v=0.05,
            w=-0.1,
            clearance=1,
            collided=False,
            epoch=E1,
        ),
    )
    s.apply("k", status(1, [("wander", 50, True, "S")], heading=-0.5, v=0.15))
    r = s.snapshot().robots["r0"]
    shown = text.behaviour_text(r, None, 0.0)
    assert "**command**: forward +0.150 m/s, heading change -0.500 rad (-29°)" in shown
    assert "**robot** (true): speed +0.050 m/s, turn rate -0.10 rad/s" in shown
    s.apply("k", status(2, [("wander", 50, True, "S")], rot_vel=0.3))
    shown = text.behaviour_text(s.snapshot().robots["r0"], None, 0.0)
    assert "forward +0.200 m/s, turn rate +0.30 rad/s" in shown
    s.apply("k", status_at(3, (("wander", 50),), E1, "wander", 0.1))
    shown = text.behaviour_text(s.snapshot().robots["r0"], None, 0.0)
    assert "forward +0.100 m/s, no turn" in shown


def test_the_panel_on_a_browserless_server_shows_removal_and_age_and_drops_the_buttons():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        now = [10.0]
        s = StackState(clock=lambda: now[0])
        p = panel.Panel(server, Scene(server), actions=None, state=s)
        s.apply("ns/services/h", table(avoid="running", follow="running"))
        feed(s, 1, [("avoid", 70, True, "S"), ("follow", 60, True, "S")])
        p.update(s.snapshot())
        assert set(p.behaviour_rows) == {"avoid", "follow"}
        assert "stale" not in p.behaviour_md.content
        s.apply("ns/services/h", table(avoid="running"))  # follow swapped out
        feed(s, 2, [("avoid", 70, True, "S"), ("follow", 60, False, "S")])
        now[0] += 2.5  # then the stack falls silent
        p.update(s.snapshot())
        assert set(p.behaviour_rows) == {"avoid"}  # its buttons went with it
        assert "removed" in p.behaviour_md.content and "stale 2.5 s" in p.behaviour_md.content
        now[0] += REMOVED_S
        p.update(s.snapshot())  # nothing new, only time: the row leaves, the age moves on
        assert "follow" not in p.behaviour_md.content
        assert "stale 7.5 s" in p.behaviour_md.content
    finally:
        server.stop()


def test_the_status_column_names_what_is_unusual():
    r = StackState(clock=lambda: 0.0)
    feed(r, 1, [("avoid", 70, True, "S")])
    robot = r.snapshot().robots["r0"]
    base = {"priority": 1, "state": "S", "active": True, "required": False}
    robot.behaviours = {
        "late": base | {"alive": True, "answered": False, "suppressed": False},
        "quiet": base | {"alive": True, "answered": True, "suppressed": True, "required": True},
    }
    rows = table_rows(text.behaviour_text(robot, None, 0.0))
    assert rows["late"].endswith("| alive, no answer |")
    assert rows["quiet"].endswith("| alive, suppressed, required |")
