"""Fault matrix: SIGKILL and SIGSTOP (then SIGCONT) of every service of a real-time stack.

One `brooks up` (real time, the arena, the default avoid, follow and wander, the dashboard on a
free port) runs as a real process for the whole module (tests/integration/fault_stack.py); the
test's own Zenoh session records r0's truth, commands, arbiter status and mapper pose. The faults
run one at a time, in file order, and each test first waits until the stack is healthy and the
robot moving. Outcomes are judged by tick numbers with the bounds stated in fault_stack.py.
docs/reliability.md lists every row with its promise.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

import pytest
from conftest import wait_for
from fault_stack import (
    DT,
    MAP_SLACK,
    RAMP_TICKS,
    REQUIRED_STOP_TICKS,
    RESTART_TICKS,
    RESUME_TICKS,
    SERVICES,
    SLACK_TICKS,
    STILL,
    STOP_S,
    WATCHDOG_STOP_TICKS,
    WATCHDOG_TICKS,
    FaultStack,
    assert_every_tick_commanded,
    assert_no_collision,
    assert_ramp_down,
    check_deferred,
    healthy,
    is_stop,
    pause,
    proc_state,
    process_of,
    restarted,
    speeds_at,
    wait_until,
)

from brooks.robots import PEOPLEBOT


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    s = FaultStack(tmp_path_factory.mktemp("faults"))
    try:
        healthy(s, timeout=120)
        yield s
    finally:
        s.close()


# --- the faults --------------------------------------------------------------------------------
@pytest.mark.timeout(180)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
def test_required_avoid_lost_stops_the_robot(stack, sig):
    """avoid is required: from the tick it misses, every command is a stop and lists it missing;
    the robot is at rest REQUIRED_STOP_TICKS later; it drives again once avoid answers."""
    s = stack
    healthy(s, turning=sig == signal.SIGSTOP)  # SIGSTOP lands on a turn: the rotation ramp
    since, row = time.monotonic(), s.table()["avoid"]
    k_sig, _ = s.signal("avoid", sig)
    if sig == signal.SIGSTOP:
        pause(s, "avoid", k_sig, cli=True)
    else:
        restarted(s, "avoid", row.restarts, row.pid)

    def back():
        return next(
            (
                st.tick
                for st in s.tape.get("status", since, k_sig + SLACK_TICKS)
                if not st.missing and any(b.name == "avoid" and b.answered for b in st.behaviours)
            ),
            None,
        )

    k_back = wait_for(back, 30, what=f"avoid answering again\n{s.logs(('avoid', 'arbiter'))}")
    s.wait_tick(k_back + 20)
    status = s.tape.get("status", since, k_sig - SLACK_TICKS, k_back - 1)
    k_miss = k_back
    for st in reversed(status):  # the run of ticks missing avoid that ends at k_back
        if "avoid" not in st.missing:
            break
        k_miss = st.tick
    assert k_miss <= k_sig + SLACK_TICKS, (
        f"avoid lost at tick {k_sig}, but the arbiter listed it missing only from {k_miss} "
        f"(status ticks {[(st.tick, st.missing) for st in status[:8]]})"
    )
    cmds = s.tape.get("cmd", since, k_miss, k_back - 1)
    moving = [(c.tick, c.v, c.rot_vel, c.heading) for c in cmds if not is_stop(c)]
    assert not moving, f"commands that move while avoid is missing: {moving[:5]}"
    assert_every_tick_commanded(s, since, k_sig + 1, k_back + 20)
    truth = s.tape.get("truth", since, k_miss - 2, k_back)
    v0, w0 = speeds_at(truth, k_miss)
    assert max(v0, w0) > 0.005, f"the robot was not moving when avoid was lost: {truth[:3]}"
    rest = assert_ramp_down(truth, k_miss, v0, w0, k_miss + REQUIRED_STOP_TICKS)
    print(
        f"avoid {sig.name}: lost at tick {k_sig}, missing from {k_miss}, stops until {k_back}, "
        f"v0 {v0:.3f} m/s w0 {w0:.3f} rad/s, at rest from {rest} ({rest - k_miss} ticks)"
    )
    if sig == signal.SIGSTOP:
        assert k_back - k_miss > REQUIRED_STOP_TICKS, "the stop was too short to judge"
    wait_for(
        lambda: any(not is_stop(c) for c in s.tape.get("cmd", since, k_back)),
        30,
        what="commands moving again",
    )
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(180)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
@pytest.mark.parametrize("name", ["follow", "wander"])
def test_optional_behaviour_lost_robot_drives_on(stack, name, sig):
    """follow or wander stopped or killed: every tick is still commanded, it is never listed
    missing, no collision; SIGSTOP: `stalled`, the same process answers after SIGCONT;
    SIGKILL: the supervisor restarts it (restarts + 1) and it answers again."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()[name]
    k_sig, _ = s.signal(name, sig)
    if sig == signal.SIGSTOP:
        pause(s, name, k_sig)
    else:
        restarted(s, name, row.restarts, row.pid)

    def back():
        return next(
            (
                st.tick
                for st in s.tape.get("status", since, k_sig + SLACK_TICKS + 1)
                if any(b.name == name and b.answered for b in st.behaviours)
            ),
            None,
        )

    k_back = wait_for(back, 30, what=f"{name} answering again\n{s.logs((name, 'arbiter'))}")
    s.wait_tick(k_back + 20)
    status = s.tape.get("status", since, k_sig + SLACK_TICKS, k_back - 1)
    assert status, f"no tick went without {name}: the fault did not take"
    assert not [st.tick for st in s.tape.get("status", since) if name in st.missing]
    forced = [st.tick for st in s.tape.get("status", since, k_sig, k_back + 20) if st.missing]
    assert len(forced) <= 5, f"ticks forced to a stop while {name} was away: {forced[:20]}"
    assert_every_tick_commanded(s, since, k_sig + 1, k_back + 20)
    print(f"{name} {sig.name}: lost at tick {k_sig}, answers again at {k_back}, forced {forced}")
    if sig == signal.SIGSTOP:
        assert s.table()[name].pid == row.pid and s.table()[name].restarts == row.restarts
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(180)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
def test_arbiter_lost_watchdog_stops_the_robot(stack, sig):
    """No commands: the simulator's watchdog stops the robot WATCHDOG_STOP_TICKS after the
    newest command; after SIGCONT or the restart commands flow on every tick again."""
    s = stack
    healthy(s, turning=sig == signal.SIGSTOP)  # SIGSTOP lands on a turn: the rotation ramp
    since, row = time.monotonic(), s.table()["arbiter"]
    k_sig, at = s.signal("arbiter", sig)
    if sig == signal.SIGSTOP:
        k_cont, resumed = pause(s, "arbiter", k_sig)
    else:
        restarted(s, "arbiter", row.restarts, row.pid)
        k_cont, resumed = k_sig, at
    with s.tape.lock:  # the newest command that reached the simulator before the signal
        c = max(m.tick for t_at, m in s.tape.items["cmd"] if t_at < at + 0.2)
    wait_for(
        lambda: s.tape.get("cmd", resumed, c + 1),
        30,
        what=f"commands after the arbiter came back\n{s.logs(('arbiter',))}",
    )
    # SIGSTOP: nothing can drive before SIGCONT; SIGKILL: before the new arbiter's first command
    k_end = k_cont if sig == signal.SIGSTOP else s.tape.get("cmd", resumed, c + 1)[0].tick
    if sig == signal.SIGSTOP:
        assert k_end - c > WATCHDOG_STOP_TICKS, f"outage ticks {c}-{k_end}: too short to judge"
    truth = s.tape.get("truth", since, c, k_end)
    v0, w0 = speeds_at(truth, c + WATCHDOG_TICKS)
    assert max(v0, w0) > 0.005, f"the robot was not moving when the watchdog fired: {truth[:3]}"
    rest = assert_ramp_down(truth, c + WATCHDOG_TICKS, v0, w0, c + WATCHDOG_STOP_TICKS)
    print(
        f"arbiter {sig.name}: newest command tick {c}, none until {k_end}, "
        f"v0 {v0:.3f} m/s w0 {w0:.3f} rad/s, "
        + (f"at rest from {rest} ({rest - c} ticks)" if rest >= 0 else "commanded before rest")
    )
    # the first commands after SIGCONT may answer ticks from before it (sonar queued while the
    # arbiter was stopped) and its current ticks follow once its session is back: wait for one
    k_back = wait_for(
        lambda: s.tape.get("cmd", resumed, k_end),
        30,
        what=f"a command for tick {k_end} or later\n{s.logs(('arbiter',))}",
    )[0].tick
    assert_every_tick_commanded(s, resumed, k_back, k_back + 20)
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(180)
@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL], ids=["SIGSTOP", "SIGKILL"])
@pytest.mark.parametrize("name", ["mapper", "viewer"])
def test_passive_service_lost_robot_drives_on(stack, name, sig):
    """The mapper or the dashboard stopped or killed: control never notices (every tick
    commanded, nothing missing); it recovers (SIGCONT: the same pid; SIGKILL: restarted) and
    serves again: the mapper's poses flow and its snapshot holds the map it had (C: durable map,
    at most MAP_SLACK points lost); the dashboard answers HTTP."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()[name]
    before = s.map_points() if name == "mapper" else None
    k_sig, at = s.signal(name, sig)
    if sig == signal.SIGSTOP:
        pause(s, name, k_sig)
    else:
        restarted(s, name, row.restarts, row.pid)
    if name == "mapper":
        wait_for(lambda: s.tape.get("pose", time.monotonic() - 1.0), 30, what="poses again")
        after = wait_for(s.map_points, 30, what="a map snapshot")
        grown = 16 * (s.tick() - k_sig + 10)
        assert before - MAP_SLACK <= after <= before + grown, (
            f"map points {before} before, {after} after ({s.logs(('mapper',))})"
        )
        print(f"mapper {sig.name}: map points {before} before, {after} after")
    else:
        wait_for(s.viewer_answers, 30, what=f"the dashboard answering\n{s.logs(('viewer',))}")
    k_end = s.tick()
    s.wait_tick(k_end + 10)
    assert_every_tick_commanded(s, since, k_sig + 1, k_end + 10)
    forced = [st.tick for st in s.tape.get("status", since, k_sig) if st.missing]
    assert len(forced) <= 5, f"ticks forced to a stop while {name} was away: {forced[:20]}"
    if sig == signal.SIGSTOP:
        assert s.table()[name].pid == row.pid
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(180)
def test_sim_sigstop_time_stands_still_then_control_resumes(stack):
    """A stopped simulator is a stopped world: no tick while stopped; after SIGCONT the ticks
    go on from the last one (same epoch, the robot where it was, paced: no burst to catch up),
    the first is commanded within SLACK_TICKS ticks and every tick after it too."""
    s = stack
    healthy(s)
    since = time.monotonic()
    s.signal("sim", signal.SIGSTOP)
    seen = wait_until(lambda: getattr(s.table().get("sim"), "state", "") == "stalled", STOP_S)
    if not seen:
        s.deferred.append(f"the supervisor's table did not show sim stalled: {s.table()['sim']}")
    time.sleep(max(0.0, since + STOP_S - time.monotonic()))
    before = s.tape.newest("truth")  # the last tick out before the stop (in flight included)
    stopped = s.tape.get("truth", since + 0.5)
    _, resumed = s.signal("sim", signal.SIGCONT)
    assert not stopped, f"ticks while the simulator was stopped: {[t.tick for t in stopped]}"
    wait_for(lambda: s.tape.get("truth", resumed), 30, what=f"ticks again\n{s.logs(('sim',))}")
    time.sleep(1.0)
    burst = s.tape.get("truth", resumed)
    first = burst[0]
    assert first.epoch == before.epoch, "SIGSTOP is not a new run"
    assert before.tick < first.tick <= before.tick + RESUME_TICKS, (
        f"tick {before.tick} before the stop, {[t.tick for t in burst]} after"
    )
    # paced at 10 ticks/s, 1 s holds about 10 ticks; catching up on 3 s would send 40
    assert len(burst) <= 20, f"{len(burst)} ticks in the first second after SIGCONT"
    assert abs(first.t - first.tick * DT) < 1e-6
    moved = math.hypot(first.x - before.x, first.y - before.y)
    assert moved <= PEOPLEBOT.max_vel * DT * (first.tick - before.tick) + 1e-6
    wait_for(lambda: s.tape.get("cmd", resumed, first.tick), 30, what="commands again")
    c = s.tape.get("cmd", resumed, first.tick)[0]
    assert c.tick <= first.tick + SLACK_TICKS, f"first command after SIGCONT at tick {c.tick}"
    print(
        f"sim SIGSTOP: last tick {before.tick}, next {first.tick}, first command {c.tick}, "
        f"{len(burst)} ticks in the first second"
    )
    assert_every_tick_commanded(s, resumed, c.tick, c.tick + 20)
    assert_no_collision(s, since)
    check_deferred(s)


@pytest.mark.timeout(180)
def test_sim_sigkill_restarts_in_a_new_epoch(stack):
    """The supervisor restarts a killed simulator; the new process is a new run (a new epoch,
    from tick 0), and its ticks are commanded, with its epoch, within RESTART_TICKS of its
    first tick and on every tick after."""
    s = stack
    healthy(s)
    since, row = time.monotonic(), s.table()["sim"]
    old = s.tape.newest("truth").epoch
    s.signal("sim", signal.SIGKILL)
    restarted(s, "sim", row.restarts, row.pid)
    wait_for(
        lambda: [t for t in s.tape.get("truth", since) if t.epoch != old],
        30,
        what=f"ticks of a new epoch\n{s.logs(('sim',))}",
    )
    new = [t for t in s.tape.get("truth", since) if t.epoch != old]
    epoch, k0 = new[0].epoch, new[0].tick
    assert k0 <= 1, f"the restarted simulator's first tick seen is {k0}"

    def commanded():
        return [c for c in s.tape.get("cmd", since, k0) if c.epoch == epoch]

    wait_for(commanded, 30, what=f"commands of epoch {epoch}\n{s.logs(('arbiter', 'avoid'))}")
    c1 = commanded()[0].tick
    assert c1 <= k0 + RESTART_TICKS, f"first tick {k0}, first command of the epoch at {c1}"
    print(f"sim SIGKILL: epoch {old} -> {epoch}, first tick {k0}, first command {c1}")
    s.wait_tick(c1 + 32)  # the command of c1 + 30 follows its truth
    ticks = {c.tick for c in commanded() if c.tick <= c1 + 30}
    assert ticks == set(range(c1, c1 + 31)), f"uncommanded: {set(range(c1, c1 + 31)) - ticks}"
    assert_no_collision(s, since)


def watchdog_log(text: str, after: int) -> tuple[list[int], list[int]]:
    """The ticks after ``after`` at which the simulator's log says its watchdog stopped r0
    (held) and at which commands moved r0 again (released)."""
    held = [int(k) for k in re.findall(r"r0: no command for .* \(step from tick (\d+)\)", text)]
    released = [int(k) for k in re.findall(r"r0: under command \(step from tick (\d+)\)", text)]
    return [k for k in held if k > after], [k for k in released if k > after]


@pytest.mark.timeout(180)
def test_supervisor_sigstop_router_frozen_watchdog_stops_the_robot(stack):
    """SIGSTOP of `brooks up` freezes its embedded router: no message moves, so no command
    reaches the simulator, whose watchdog stops the robot. After SIGCONT the ticks the test sees
    before the first new command are at rest, the robot moved no further than the watchdog and
    the ramp allow, every tick is commanded again, and no service died."""
    s = stack
    healthy(s)
    since, table = time.monotonic(), s.table()
    before = s.tape.newest("truth")
    with s.tape.lock:
        v0 = max([abs(before.v)] + [abs(m.v) for _, m in s.tape.items["cmd"][-5:]])
    mark = len(s.logs(("sim",), tail=10**9))  # judge only what the sim logs from here on
    s.signal("supervisor", signal.SIGSTOP)
    time.sleep(STOP_S)
    _, resumed = s.signal("supervisor", signal.SIGCONT)
    wait_for(lambda: s.tape.get("cmd", resumed), 30, what=f"commands again\n{s.logs()}")
    c = s.tape.get("cmd", resumed)[0].tick
    s.wait_tick(c + 20)
    truth = s.tape.get("truth", resumed)
    first = truth[0]
    assert first.tick - before.tick > WATCHDOG_STOP_TICKS, (
        f"the simulator ran only ticks {before.tick}-{first.tick} while the router was frozen"
    )
    # Every session's lease lapses while the router is frozen, and each reconnects on SIGCONT
    # in its own order, so the tape may miss the first ticks after it: the simulator's log says
    # when its watchdog held the robot and when commands moved it again.
    held, released = watchdog_log(s.logs(("sim",), tail=10**9)[mark:], after=before.tick)
    assert held and held[0] <= before.tick + WATCHDOG_TICKS + SLACK_TICKS, (
        f"the watchdog did not stop r0 within {WATCHDOG_TICKS} ticks of tick {before.tick}: "
        f"held at {held}\n{s.logs(('sim',))}"
    )
    assert released and released[0] >= before.tick + STOP_S / DT - SLACK_TICKS, (
        f"r0 was commanded again at tick {released[:1]} while the router was frozen "
        f"(ticks {before.tick}-{before.tick + round(STOP_S / DT)})"
    )
    k, j = held[0], released[0]
    idle = [t for t in truth if k + RAMP_TICKS < t.tick <= j]  # truth j moved on the step from j-1
    moving = [(t.tick, t.v, t.w) for t in idle if abs(t.v) > STILL or abs(t.w) > STILL]
    assert not moving, f"the robot moved while the watchdog held it (ticks {k}-{j}): {moving[:5]}"
    reach = v0 * (WATCHDOG_TICKS + SLACK_TICKS + 1) * DT + v0**2 / (2 * PEOPLEBOT.trans_decel)
    moved = math.hypot(first.x - before.x, first.y - before.y)
    assert moved <= reach + 0.01, f"moved {moved:.3f} m, the watchdog allows {reach:.3f} m"
    print(
        f"supervisor SIGSTOP: ticks {before.tick} -> {first.tick} unseen, first command {c}, "
        f"held {k}-{j} by the watchdog ({len(idle)} of its ticks seen, at rest), "
        f"moved {moved:.3f} m (allowed {reach:.3f}, v0 {v0:.3f})"
    )
    assert_every_tick_commanded(s, resumed, c, c + 20)
    after = s.table()
    assert {n: r.restarts for n, r in after.items()} == {n: r.restarts for n, r in table.items()}, (
        "a service died while the router was frozen"
    )
    assert_no_collision(s, since)
    healthy(s)


@pytest.mark.timeout(120)
def test_supervisor_sigkill_takes_every_child_with_it(stack):
    """SIGKILL of `brooks up`: every child gets SIGKILL from the kernel (PR_SET_PDEATHSIG) and
    exits; no orphan is left to drive (no process names the stack's namespace)."""
    s = stack
    healthy(s)
    pids = [r.pid for r in s.table().values() if r.pid]
    assert len(pids) == len(SERVICES) and process_of(s.ns)
    _, at = s.signal("supervisor", signal.SIGKILL)
    try:
        assert s.proc.wait(10) == -signal.SIGKILL
        wait_for(lambda: not process_of(s.ns), 15, what=f"no process left naming {s.ns}")
        # a dying process empties its cmdline before it is a zombie: wait for the state too
        wait_for(
            lambda: not [p for p in pids if proc_state(p) not in ("", "Z")],
            5,
            what="every child exited",
        )
    finally:  # orphans (the failure) must not outlive the test
        for pid in process_of(s.ns):
            os.kill(pid, signal.SIGKILL)
    print(f"supervisor SIGKILL: {len(pids)} children gone {time.monotonic() - at:.2f} s after")


def test_no_collision_tick_throughout(stack):
    """Across every fault above, and between them, the robot never touched anything."""
    truth = stack.tape.get("truth")
    assert len(truth) > 300, f"only {len(truth)} ticks recorded"  # 16 faults, >= 20 ticks each
    hits = sorted({(t.epoch, t.tick) for t in truth if t.collided})
    assert not hits, f"collision ticks (epoch, tick): {hits[:20]}"
