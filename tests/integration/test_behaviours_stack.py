"""The behaviour stack over the real router: sim (lock-step) + avoid + follow + wander + arbiter.

The test is the lock-step starter: it waits until every token is live, then resumes the sim.
"""

from __future__ import annotations

import math
import threading

import pytest

from brooks import bus
from brooks.messages import ArbiterStatus, Command, Reply, SimControl, Truth
from tests.conftest import wait_for

BEHAVIOURS = ("avoid", "follow", "wander")


class Recorder:
    """Keeps every command, status and truth the test hears, by tick."""

    def __init__(self, session, keys, robot="r0"):
        self.lock = threading.Lock()
        self.cmds: dict[int, Command] = {}
        self.status: dict[int, ArbiterStatus] = {}
        self.truth: dict[int, Truth] = {}
        self.inbox = bus.Inbox((Command, ArbiterStatus, Truth), name="test")
        self.subs = [
            session.declare_subscriber(k, self.inbox)
            for k in (keys.cmd(robot), keys.arbiter_status(robot), keys.truth(robot))
        ]

    def pump(self) -> int:
        for _key, msg in self.inbox.drain():
            table = {Command: self.cmds, ArbiterStatus: self.status, Truth: self.truth}
            table[type(msg)][msg.tick] = msg
        return max(self.cmds, default=-1)


def start_control(services, router, client, behaviours, *, behaviour_args=(), arbiter_args=()):
    """sim (lock-step, the arena, seed 1), one service per behaviour and the arbiter, up once
    every behaviour token and the arbiter's are live (the sim still paused); name -> Child."""
    keys = router.keys
    services.start("sim", "sim", "--mode", "lockstep", "--map", "arena", "--seed", "1")
    kids = {n: services.start(n, "behaviour", n, *behaviour_args) for n in behaviours}
    services.start("arbiter", "arbiter", *arbiter_args)
    wait_for(
        lambda: bus.alive_names(client, keys.alive_behaviours("r0")) >= set(behaviours),
        timeout=60,
        what="behaviour tokens",
    )
    wait_for(
        lambda: "arbiter" in bus.alive_names(client, keys.alive_controllers("r0")),
        timeout=60,
        what="arbiter token",
    )
    return kids


def resume(client, keys) -> None:
    """Start the paused lock-step sim (the test is the starter)."""
    [reply] = bus.request(client, keys.sim_control(), SimControl(op="resume"), Reply)
    assert reply.ok


def start_stack(services, router, client):
    kids = start_control(services, router, client, BEHAVIOURS, behaviour_args=("--seed", "1"))
    assert {"sim", "avoid.r0", "follow.r0", "wander.r0", "arbiter.r0"} <= bus.alive_names(
        client, router.keys.alive_all()
    )
    return kids


@pytest.mark.timeout(120)
def test_stack_commands_every_tick_and_survives_a_killed_behaviour(services, router, client):
    keys = router.keys
    rec = Recorder(client, keys)
    kids = start_stack(services, router, client)
    resume(client, keys)

    wait_for(lambda: rec.pump() >= 150, timeout=60, what="150 ticks of commands")
    # every tick from 0 was answered, by the arbiter, with all three behaviours answering
    assert set(range(150)) <= set(rec.cmds)
    assert all(rec.cmds[k].source == "arbiter" for k in range(150))
    answered = [s for s in rec.status.values() if all(b.answered for b in s.behaviours)]
    assert len(answered) >= 140
    assert {b.name for b in rec.status[100].behaviours} == set(BEHAVIOURS)
    t0, t1 = rec.truth[0], rec.truth[max(rec.truth)]
    assert math.hypot(t1.x - t0.x, t1.y - t0.y) > 0.1 or abs(t1.theta - t0.theta) > 0.1
    assert any(rec.cmds[k].v > 0 for k in range(150))

    kids["follow"].kill()  # SIGKILL: its tokens vanish with its socket
    killed_at = rec.pump()
    wait_for(lambda: rec.pump() >= killed_at + 200, timeout=60, what="200 ticks after the kill")
    last = max(rec.cmds)
    assert set(range(killed_at, last + 1)) <= set(rec.cmds)  # no tick went unanswered
    late = rec.status[max(k for k in rec.status if k <= last)]  # status follows its command
    rows = {b.name: b for b in late.behaviours}
    assert not rows["follow"].alive and rows["wander"].alive and rows["avoid"].alive
    assert late.winner in ("avoid", "wander")
    after = [rec.truth[k] for k in sorted(rec.truth) if k > killed_at + 5]
    moved = sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(after, after[1:], strict=False))
    assert moved > 0.1  # still driving, on wander and avoid
    assert all(not t.collided for t in rec.truth.values())
