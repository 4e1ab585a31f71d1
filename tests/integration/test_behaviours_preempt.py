"""A running behaviour service is told when a higher priority takes the control it had.

sim (lock-step, the arena, seed 1) + cruise (priority 10, always an opinion) + avoid (70) +
arbiter over the real router. Cruise drives straight on until something is near; then avoid
wins, and the cruise service must log "cruise: pre-empted by avoid at tick K" for the first tick
K avoid won after a tick cruise won. Avoid, which only ever yields, is never pre-empted. Forged
statuses (far ahead, another run, another robot, undecodable) are counted and dropped.
"""

from __future__ import annotations

import re
from dataclasses import replace

import pytest
from conftest import wait_for

from brooks import bus
from brooks.codec import encode
from brooks.messages import ArbiterStatus
from tests.integration.test_behaviours_stack import resume, start_control


def first_takeover(statuses: dict[int, ArbiterStatus]) -> int | None:
    """The first tick avoid won right after a tick cruise won (cruise still active)."""
    ticks = sorted(statuses)
    for prev, k in zip(ticks, ticks[1:], strict=False):
        if statuses[prev].winner == "cruise" and statuses[k].winner == "avoid":
            rows = {b.name: b for b in statuses[k].behaviours}
            if rows["cruise"].active:
                return k
    return None


@pytest.mark.timeout(240)
def test_a_running_behaviour_logs_its_preemption(services, router, client):
    keys = router.keys
    statuses: dict[int, ArbiterStatus] = {}
    inbox = bus.Inbox(ArbiterStatus, name="test")
    sub = client.declare_subscriber(keys.arbiter_status("r0"), inbox)
    kids = start_control(services, router, client, ("cruise", "avoid"))
    resume(client, keys)

    def takeover():
        for _key, msg in inbox.drain():
            statuses[msg.tick] = msg
        return first_takeover(statuses)

    tick = wait_for(takeover, timeout=150, what="avoid taking over from cruise")
    line = f"cruise: pre-empted by avoid at tick {tick}"
    wait_for(lambda: line in kids["cruise"].log_text(), timeout=30, what=repr(line))
    assert "pre-empted" not in kids["avoid"].log_text()
    # once per spell of control: each line follows a tick cruise won
    log = kids["cruise"].log_text()
    told = [int(k) for k in re.findall(r"pre-empted by avoid at tick (\d+)", log)]
    assert tick in told
    assert all(statuses[k - 1].winner == "cruise" for k in told if k - 1 in statuses)

    # hostile statuses are counted and dropped like any message: far ahead, another run well
    # into it, another robot's, and bytes that do not decode; cruise goes on answering
    newest = statuses[max(statuses)]
    forged = [
        replace(newest, tick=2**40, winner="avoid"),
        replace(newest, tick=900, epoch=newest.epoch ^ 1, winner="avoid"),
        replace(newest, robot="r1", winner="avoid"),
    ]
    for msg in forged:
        client.put(keys.arbiter_status("r0"), encode(msg))
    client.put(keys.arbiter_status("r0"), b"\x00 not a message")
    wait_for(
        lambda: kids["cruise"].log_text().count("rejected message") >= 4,
        timeout=30,
        what="four rejected statuses in cruise's log",
    )
    again = max(statuses) + 30
    wait_for(lambda: takeover() is not None and max(statuses) >= again, 60, what="30 more ticks")
    rows = {b.name: b for b in statuses[max(statuses)].behaviours}
    assert rows["cruise"].alive and rows["cruise"].answered, "cruise stopped answering"
    sub.undeclare()
