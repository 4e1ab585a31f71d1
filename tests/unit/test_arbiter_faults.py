"""The arbiter's bookkeeping under faults (no Zenoh): resets, forged ticks, bounded names,
required behaviours, stalls."""

from __future__ import annotations

import pytest
from brooks.services.arbiter.book import FORGET_S, MAX_BEHAVIOURS, Arbiter
from brooks.services.arbiter.service import cli

from brooks.codec import encode
from brooks.messages import Channel, Desire

E1, E2 = 111, 222  # two run epochs


def desire(name, tick, prio=50, v=0.1, epoch=E1, robot="r0"):
    vel = Channel(v) if v is not None else None
    return Desire(
        robot=robot,
        name=name,
        tick=tick,
        t=tick * 0.1,
        priority=prio,
        state="S",
        vel=vel,
        epoch=epoch,
    )


def step(a, tick, names, now, epoch=E1, live=None, v=0.1):
    """Open ``tick``, have ``names`` answer it, return what is due."""
    a.on_sonar(tick, tick * 0.1, now, epoch=epoch)
    for n in names:
        a.on_desire(n, desire(n, tick, v=v, epoch=epoch), now)
    return a.due(now, set(names) if live is None else live)


def test_reset_resumes_at_once_with_the_new_epoch():
    a = Arbiter("r0", deadline=1.0)
    for k in range(3215, 3221):
        [v] = step(a, k, ["w"], now=k * 0.1)
        assert (v.cmd.tick, v.cmd.epoch, v.cmd.v) == (k, E1, 0.1)
    [v] = step(a, 0, ["w"], now=400.0, epoch=E2)  # the reset: tick 0 of a new epoch
    assert (v.cmd.tick, v.cmd.epoch, v.cmd.v) == (0, E2, 0.1)
    assert v.status().epoch == E2
    [v] = step(a, 1, ["w"], now=400.1, epoch=E2)
    assert v.cmd.tick == 1 and a.runs == 2
    # a late desire of the old run does not count in the new one
    a.on_sonar(2, 0.2, 400.2, epoch=E2)
    assert not a.on_desire("w", desire("w", 2, epoch=E1), 400.2)
    assert a.due(400.25, {"w"}) == []  # still waiting for w's desire of this run


def test_desire_of_the_new_run_before_its_sonar_counts():
    a = Arbiter("r0", deadline=1.0)
    step(a, 500, ["w"], now=0.0)
    assert not a.on_desire("w", desire("w", 0, v=0.3, epoch=E2), 1.0)  # overtook the sonar
    [v] = step(a, 0, [], now=1.0, epoch=E2, live={"w"})
    assert (v.cmd.tick, v.cmd.v, v.cmd.epoch) == (0, 0.3, E2)


def test_far_future_tick_does_not_freeze_control():
    a = Arbiter("r0", deadline=1.0)
    step(a, 10, ["w"], now=0.0)
    assert a.on_sonar(2**40, 0.0, 0.05, epoch=E1) == "ahead"  # the gate drops it
    [v] = step(a, 11, ["w"], now=0.1)
    assert v.cmd.tick == 11 and v.cmd.v == 0.1
    # one within the gate's reach: it is opened (and resolved as a stop), but the real
    # ticks after it are still answered, each as its behaviours answer
    a.on_sonar(40, 4.0, 0.15, epoch=E1)
    out = step(a, 12, ["w"], now=0.2)
    assert [x.cmd.tick for x in out] == [12] and out[0].cmd.v == 0.1
    [v] = step(a, 13, ["w"], now=0.3)
    assert v.cmd.tick == 13 and v.cmd.v == 0.1


def test_old_epoch_mid_run_is_dropped():
    a = Arbiter("r0", deadline=1.0)
    step(a, 300, ["w"], now=0.0)
    assert a.on_sonar(900, 90.0, 0.05, epoch=E2) == "old"
    [v] = step(a, 301, ["w"], now=0.1)
    assert (v.cmd.tick, v.cmd.epoch) == (301, E1)


def test_duplicate_sonar_is_not_resolved_twice():
    a = Arbiter("r0", deadline=1.0)
    assert len(step(a, 5, ["w"], now=0.0)) == 1
    a.on_sonar(5, 0.5, 0.01, epoch=E1)
    assert a.due(2.0, {"w"}) == []


def test_names_are_checked_and_bounded():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    assert not a.on_desire("x" * 5000, desire("w", 1), 0.0)
    assert "64 characters" in a.refusal
    assert not a.on_desire("bad name", desire("w", 1), 0.0) and a.refusal
    for i in range(3000):
        a.on_desire(f"b{i}", desire(f"b{i}", 1), 0.0)
    assert len(a.seen) == MAX_BEHAVIOURS and a.refusal.startswith("more than 32")
    # a live behaviour still gets in, pushing out a name that is neither live nor heard lately
    a.due(0.0, {"avoid"})
    assert a.on_desire("avoid", desire("avoid", 1, prio=70), 0.01) and a.refusal is None
    [v] = a.due(0.02, {"avoid"})
    status = v.status()
    assert len(status.behaviours) <= MAX_BEHAVIOURS and "avoid" in a.seen
    assert len(encode(status)) < 8192  # was 68 KB per tick with 3,000 names
    # names neither live nor heard for FORGET_S are forgotten
    a.on_sonar(2, 0.2, FORGET_S + 1.0, epoch=E1)
    a.on_desire("avoid", desire("avoid", 2, prio=70), FORGET_S + 1.0)
    a.due(FORGET_S + 1.0, {"avoid"})
    assert set(a.seen) == {"avoid"}


def test_key_name_counts_not_desire_name():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    a.on_desire("avoid", desire("not-avoid", 1, prio=70, v=0.2), 0.0)
    [v] = a.due(0.0, {"avoid"})
    assert [b.name for b in v.status().behaviours] == ["avoid"]


def test_too_many_live_tokens_are_bounded():
    a = Arbiter("r0", deadline=1.0, require=("avoid",))
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    live = {f"t{i}" for i in range(100)} | {"avoid", "x" * 100}
    [v] = a.due(2.0, live)
    assert len(v.live) == MAX_BEHAVIOURS and "avoid" in v.live


def test_desire_for_another_robot_is_refused():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    assert not a.on_desire("w", desire("w", 1, robot="r1"), 0.0)
    assert "r1" in a.refusal
    [v] = a.due(0.0, set())
    assert v.cmd.v == 0.0 and v.got == {}


def test_required_not_live_means_stop_at_once():
    a = Arbiter("r0", deadline=1.0, require=("avoid",))
    [v] = step(a, 1, ["cruise"], now=0.0)  # avoid is not live: nothing to wait for
    assert (v.cmd.v, v.cmd.rot_vel, v.cmd.heading) == (0.0, 0.0, None)
    s = v.status()
    assert s.missing == ["avoid"] and s.winner == ""
    rows = {b.name: b for b in s.behaviours}
    assert rows["avoid"].required and not rows["avoid"].alive
    assert not rows["cruise"].required and rows["cruise"].answered


def test_required_late_means_stop_at_the_deadline_and_shows_the_stall():
    a = Arbiter("r0", deadline=0.05, require=("avoid",))
    live = {"avoid", "cruise"}
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    a.on_desire("cruise", desire("cruise", 1, prio=10, v=0.2), 0.001)
    assert a.due(0.04, live) == []  # within the deadline: wait for avoid
    [v] = a.due(0.05, live)  # avoid stalled: noticed in this tick
    assert v.cmd.v == 0.0 and v.cmd.rot_vel == 0.0
    s = v.status()
    rows = {b.name: b for b in s.behaviours}
    assert rows["avoid"].alive and not rows["avoid"].answered and s.missing == ["avoid"]
    assert a.late == {"avoid": 1}
    # avoid answers again: control returns
    a.on_sonar(2, 0.2, 0.1, epoch=E1)
    a.on_desire("cruise", desire("cruise", 2, prio=10, v=0.2), 0.1)
    a.on_desire("avoid", desire("avoid", 2, prio=70, v=None), 0.1)
    [v] = a.due(0.1, live)
    assert v.cmd.v == 0.2 and v.status().missing == [] and v.status().winner == "cruise"


def test_stall_of_an_optional_behaviour_shows_in_its_tick():
    a = Arbiter("r0", deadline=0.05)
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    a.on_desire("cruise", desire("cruise", 1, prio=10, v=0.2), 0.0)
    [v] = a.due(0.05, {"cruise", "wander"})
    rows = {b.name: b for b in v.status().behaviours}
    assert rows["wander"].alive and not rows["wander"].answered
    assert v.cmd.v == 0.2 and a.late == {"wander": 1}


def test_status_never_raises():
    a = Arbiter("r0", deadline=1.0)
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    a.on_desire("w", desire("w", 1), 0.0)
    [v] = a.due(0.0, {"w"})
    v.seen["y" * 5000] = (1, "S")  # cannot happen through on_desire; the guard still holds
    s = v.status()
    assert [b.name for b in s.behaviours] == ["w"]


def test_memory_stays_bounded_under_future_desires():
    a = Arbiter("r0", deadline=1.0)
    for k in range(1000):
        a.on_sonar(k, k * 0.1, k * 0.1, epoch=E1)
        for j in range(1, 60):  # desires for ticks far ahead are not kept
            a.on_desire("w", desire("w", k + j * 7), k * 0.1)
        a.due(k * 0.1, {"w"})
    assert len(a.desires) <= 3 and len(a.open) <= 1 and len(a.done) <= 128


def test_require_flag_checks_names(capsys):
    for bad in (
        ["--require", "a b"],
        ["--require", "x" * 65],
        ["--require", ",".join(f"n{i}" for i in range(33))],
    ):
        with pytest.raises(SystemExit) as exc:
            cli(bad)
        assert exc.value.code == 2
    assert "--require" in capsys.readouterr().err


def test_a_resolution_that_is_no_valid_command_stops_and_closes_the_tick():
    """Desires are checked on arrival; should an absurd one get through anyway, the tick is
    answered with a stop and closed, never left open to fail again on every message."""
    a = Arbiter("r0", deadline=0.05)
    a.on_sonar(1, 0.1, 0.0, epoch=E1)
    d = desire("cruise", 1, prio=10, v=0.2)
    d.vel.value = 1e12  # past the checks, as a bug might
    a.on_desire("cruise", d, 0.001)
    [v] = a.due(0.01, {"cruise"})
    assert v.cmd.v == 0.0 and v.cmd.rot_vel == 0.0 and v.cmd.epoch == E1
    assert a.due(1.0, {"cruise"}) == []  # closed
    a.on_sonar(2, 0.2, 0.1, epoch=E1)
    a.on_desire("cruise", desire("cruise", 2, prio=10, v=0.2), 0.1)
    [v] = a.due(0.1, {"cruise"})
    assert v.cmd.v == 0.2
