"""The dashboard's feed over a real router, fed hostile messages: oversized payloads, wrong
types, a robot field that is not the key's, robots the world does not list, far-future ticks,
foreign epochs, a flood of behaviour names, an outsized supervisor table and tables that are no
tables. Each is refused or bounded, what the panel would show stays short, and the live run is
still shown afterwards."""

from __future__ import annotations

import threading

import pytest
from brooks.viewer import text
from brooks.viewer.actions import Actions
from brooks.viewer.feed import ViewerNode
from brooks.viewer.state import MAX_SERVICES, StackState

from brooks import bus
from brooks.codec import encode
from brooks.messages import (
    ArbiterStatus,
    Clock,
    Reply,
    ServiceInfo,
    SupervisorReply,
    Truth,
    WorldInfo,
)
from tests.conftest import clock_at, status_at, truth_at, wait_for

E1, E2 = 1234, 5678


def truth(tick: int, epoch: int, robot: str = "r0", x: float = 0.0) -> Truth:
    return truth_at(tick, robot, epoch, x)


def clock(tick: int, epoch: int) -> Clock:
    return clock_at(tick, epoch)


def status(tick: int, epoch: int, names, winner: str = "avoid") -> ArbiterStatus:
    return status_at(tick, names, epoch, winner)


@pytest.mark.timeout(120)
def test_hostile_messages_are_refused_or_bounded_and_the_live_run_still_shows(router, client):
    keys = router.keys
    ns = keys.ns
    world = WorldInfo(name="w", walls=[], points=[], robots=["r0"], dt=0.1, mode="realtime")
    # 150 stalled behaviours with 200-character names (name, kind, impl, pid, state, restarts,
    # uptime s)
    big_table = [
        ServiceInfo(f"{'s' * 200}{i}", "behaviour", "x", 1, "stalled", 0, 1.0) for i in range(150)
    ]
    served = [bus.serve(client, keys.world(), lambda _r: world)]
    state = StackState(clock=lambda: 0.0)  # the gates' quiet second never passes: no timing luck
    stop = threading.Event()
    with bus.open_session(router.bus) as session:
        feed = ViewerNode(session, keys, state, retry=0.2)
        worker = threading.Thread(target=feed.run, args=(stop,), daemon=True)
        worker.start()
        try:
            wait_for(lambda: state.snapshot().world is not None, what="the world")

            def put(key: str, msg) -> None:
                client.put(f"{ns}/{key}", msg if isinstance(msg, bytes) else encode(msg))

            # the supervisors' tables: one huge, one not a table, one not decodable, one too big
            put("services/h", SupervisorReply(ok=True, services=big_table, host="h"))
            wait_for(lambda: state.snapshot().services, what="the supervisor's table")
            put("services/h2", clock(1, E1))
            put("services/h3", b"\x81\xff")
            put("services/h4", b"x" * (1 << 20))

            for k in range(30):  # the live run
                put("r0/truth", truth(k, E1))
                put("clock", clock(k, E1))
            wait_for(lambda: (c := state.snapshot().clock) and c.tick == 29, what="tick 29")
            rejected = {t: i.rejected for t, i in feed.inboxes.items()}
            put("r0/truth", b"\x81" + b"x" * 100_000)  # over Truth's 64 KiB: refused unread
            put("r0/arbiter/status", b"x" * (1 << 20))  # over ArbiterStatus's 256 KiB
            put("r0/truth", clock(30, E1))  # a Clock where a Truth belongs
            put("r0/truth", truth(30, E1, robot="r1", x=7.0))  # not the key's robot
            put("r9/truth", truth(30, E1, robot="r9"))  # a robot the world does not list
            put("clock", clock(2**52, E1))  # far in the future
            put("r0/truth", truth(2**52, E1, x=8.0))
            put("clock", clock(5000, 999))  # another run, well into it
            put("r0/truth", truth(5000, 999, x=9.0))
            flood = [("avoid", 70)] + [(f"{'n' * 90}{i}", i % 60) for i in range(1000)]
            put("r0/arbiter/status", status(29, E1, flood, winner="w" * 4000))
            put("r0/truth", truth(31, E1, x=1.0))  # the live run goes on
            put("clock", clock(31, E1))

            def caught_up():
                snap = state.snapshot()
                r = snap.robots["r0"]
                return snap.clock.tick == 31 and r.truth.tick == 31 and r.status and snap

            snap = wait_for(caught_up, what="the live run after the hostile messages")
            tables = feed.inboxes["services/*"]
            wait_for(lambda: tables.rejected == 3, what="the three tables that are no tables")
        finally:
            stop.set()
            worker.join(5)
            feed.close()
    for s in served:
        s.undeclare()
    grew = {t: i.rejected - rejected[t] for t, i in feed.inboxes.items()}
    assert grew["*/truth"] == 3 and grew["*/arbiter/status"] == 1, grew
    assert {s.host for s in snap.services} == {"h"}
    r = snap.robots["r0"]
    assert set(snap.robots) == {"r0"} and r.truth.x == 1.0 and snap.clock.epoch == E1
    assert snap.ignored == {"old run": 2, "far ahead": 2, "unknown robot": 1}
    assert len(r.behaviours) == 32 and "avoid" in r.behaviours
    assert len(snap.services) == MAX_SERVICES
    for shown in (text.clock_text(snap), text.health_text(snap), text.behaviour_text(r)):
        assert max(len(line) for line in shown.splitlines()) < 600, shown[:2000]
    assert "...(4000 chars)" in text.behaviour_text(r)
    assert "and 56 more" in text.health_text(snap)  # 8 named of the 64 kept
    assert feed.dropped == 0


@pytest.mark.timeout(60)
def test_a_long_or_markup_answer_to_a_button_is_clipped_for_the_panel(router, client):
    keys = router.keys
    long = "<b>" + "|x_" * 1300  # 3903 characters, within the codec's 4096
    served = [
        bus.serve(client, keys.supervisor("h"), lambda _r: SupervisorReply(ok=False, message=long)),
        bus.serve(client, keys.sim_control(), lambda _r: Reply(ok=False, message=long)),
    ]
    try:
        with bus.open_session(router.bus) as session:
            acts = Actions(session, keys)
            answers = [acts.behaviour("kill", "wander"), acts.sim("reset")]
    finally:
        for s in served:
            s.undeclare()
    for shown in answers:
        assert "refused" in shown and "...(3903 chars)" in shown, shown
        assert len(shown) < 400 and "<b>" not in shown and "\\<b\\>" in shown
