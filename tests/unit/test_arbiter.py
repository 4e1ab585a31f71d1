"""Unit tests of the arbiter's per-tick bookkeeping (no Zenoh)."""

from __future__ import annotations

from brooks.services.arbiter.service import Arbiter, default_deadline

from brooks.messages import Channel, Desire, WorldInfo


def desire(name, tick, prio, v=None, state="S"):
    vel = Channel(v) if v is not None else None
    return Desire(
        robot="r0", name=name, tick=tick, t=tick * 0.1, priority=prio, state=state, vel=vel
    )


def due(a: Arbiter, now: float, live: set[str]) -> list:
    """``Arbiter.due`` as (command, status) pairs."""
    return [(v.cmd, v.status()) for v in a.due(now, live)]


def test_resolves_when_every_live_behaviour_answered():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(5, 0.5, now=0.0)
    a.on_desire("wander", desire("wander", 5, 50, v=0.05))
    assert due(a, 0.1, {"wander", "avoid"}) == []  # avoid has not answered yet
    a.on_desire("avoid", desire("avoid", 5, 70, state="IDLE"))  # explicit no opinion
    [(cmd, status)] = due(a, 0.1, {"wander", "avoid"})
    assert (cmd.tick, cmd.v, cmd.rot_vel, cmd.source) == (5, 0.05, 0.0, "arbiter")
    assert status.winner == "wander"
    rows = {b.name: b for b in status.behaviours}
    assert rows["avoid"].answered and not rows["avoid"].active and rows["avoid"].state == "IDLE"
    assert rows["wander"].active and not rows["wander"].suppressed


def test_deadline_resolves_without_the_missing_one():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(1, 0.1, now=0.0)
    a.on_desire("wander", desire("wander", 1, 50, v=0.05))
    assert due(a, 0.5, {"wander", "follow"}) == []
    [(cmd, status)] = due(a, 1.0, {"wander", "follow"})
    assert cmd.v == 0.05
    assert not {b.name: b for b in status.behaviours}["follow"].answered


def test_old_ticks_and_dead_behaviours_never_count():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(2, 0.2, now=0.0)
    a.on_desire("avoid", desire("avoid", 2, 70, v=0.3))  # from a behaviour now dead
    [(cmd, status)] = due(a, 0.0, set())  # nobody live: stop at once
    assert cmd.v == 0.0 and cmd.rot_vel == 0.0 and status.winner == ""
    assert not a.on_desire("wander", desire("wander", 2, 50, v=0.05))  # tick 2 is done
    a.on_sonar(3, 0.3, now=0.1)
    a.on_desire("wander", desire("wander", 2, 50, v=0.05))
    [(cmd, _)] = due(a, 1.2, {"wander"})  # the deadline passes, no fresh desire
    assert (cmd.tick, cmd.v) == (3, 0.0)  # a stop, not the last command repeated


def test_a_newer_tick_makes_the_older_due():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(1, 0.1, now=0.0)
    a.on_sonar(2, 0.2, now=0.05)
    a.on_desire("w", desire("w", 2, 50, v=0.1))
    out = due(a, 0.06, {"w"})
    assert [c.tick for c, _ in out] == [1, 2] and out[1][0].v == 0.1


def test_desire_for_another_robot_is_ignored():
    a = Arbiter("r0", deadline=1.0)
    d = Desire(robot="r1", name="w", tick=1, t=0.1, priority=50, state="S", vel=Channel(0.1))
    assert not a.on_desire("w", d)


def test_default_deadline():
    w = WorldInfo(name="a", walls=[], points=[], robots=["r0"], dt=0.1, mode="realtime")
    assert default_deadline(w) == 0.05
    w.mode = "lockstep"
    assert default_deadline(w) == 1.0
