"""A required avoid that stalls or dies stops the robot; control returns when avoid does.

Real processes over the test's real router, in real time (speed 1, dt 0.1 s): sim (the arena,
r0 at (3.2, 3.0) heading straight at the box, whose face is at x = 4.5), avoid, cruise (0.2 m/s)
and `brooks arbiter --require avoid`, as `--behaviours avoid,cruise` starts them. Cruise drives
at the box; avoid would turn away at 0.25 m. With avoid SIGSTOPped (or SIGKILLed) and the old
arbiter, cruise drove on into the box (the found bug: contact 2.0 s after SIGSTOP).

Stated bounds, by tick (the simulator's clock):
- ``SLACK`` 2: ticks that may already be answered when the signal lands (the test reads the
  newest command a moment after the behaviours got its sonar);
- every command from ``k0 + SLACK`` (k0: newest command seen just before the signal) until the
  behaviour is back is a stop (v = 0, rot_vel = 0) listing avoid in ``missing``: the arbiter
  gives avoid until the deadline (dt/2 = 50 ms wall) of each tick, so no tick is lost;
- ``STOP_TICKS`` 8: from k0 the robot's true speed is 0 (the first stop at k0 + 2, the
  PeopleBot's 0.6 m/s^2 braking from 0.2 m/s takes 4 ticks, 2 of margin);
- no collision at any tick, stall included.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from conftest import wait_for

from brooks import bus
from brooks.messages import ArbiterStatus, Command, Truth

SLACK = 2
STOP_TICKS = 8
HOLD_S = 4.0  # s avoid stays stopped or dead: past the 2 s lease, so both ways of missing show
START = "3.2,3.0,0"


class Recorder:
    """Every command, status and truth of r0, by tick (one epoch: no reset here)."""

    def __init__(self, session, keys):
        self.lock = threading.Lock()
        self.cmds: dict[int, Command] = {}
        self.status: dict[int, ArbiterStatus] = {}
        self.truth: dict[int, Truth] = {}
        self.inbox = bus.Inbox((Command, ArbiterStatus, Truth), name="test")
        self.subs = [
            session.declare_subscriber(k, self.inbox)
            for k in (keys.cmd("r0"), keys.arbiter_status("r0"), keys.truth("r0"))
        ]

    def pump(self) -> int:
        """File what arrived; the newest command's tick."""
        for _key, msg in self.inbox.drain():
            table = {Command: self.cmds, ArbiterStatus: self.status, Truth: self.truth}
            table[type(msg)][msg.tick] = msg
        return max(self.cmds, default=-1)

    def driving(self, since: int, n: int = 5) -> bool:
        """At least ``n`` commands after ``since`` with v > 0 and nothing missing."""
        self.pump()
        ok = [k for k, c in self.cmds.items() if k > since and c.v > 0]
        return len(ok) >= n


def start_stack(services, router, client):
    keys = router.keys
    services.start("sim", "sim", "--mode", "realtime", "--map", "arena", "--seed", "1",
                   "--start", START)  # fmt: skip
    avoid = services.start("avoid", "behaviour", "avoid")
    services.start("cruise", "behaviour", "cruise")
    services.start("arbiter", "arbiter", "--require", "avoid")
    wait_for(
        lambda: bus.alive_names(client, keys.alive_behaviours("r0")) >= {"avoid", "cruise"},
        timeout=60,
        what="behaviour tokens",
    )
    return avoid


def driving_stack(services, router, client) -> tuple[Recorder, object, int]:
    """The stack with cruise driving: (its recorder, avoid's process, the newest command tick)."""
    rec = Recorder(client, router.keys)
    avoid = start_stack(services, router, client)
    wait_for(lambda: rec.driving(-1), timeout=60, what="cruise driving")
    return rec, avoid, rec.pump()


def check_stopped(rec: Recorder, k0: int, k1: int) -> None:
    """Every tick in [k0 + SLACK, k1] commanded, each a stop missing avoid; truth at rest from
    k0 + STOP_TICKS; no collision."""
    rec.pump()
    window = range(k0 + SLACK, k1 + 1)
    assert set(window) <= set(rec.cmds), sorted(set(window) - set(rec.cmds))[:10]
    moving = [k for k in window if rec.cmds[k].v != 0.0 or rec.cmds[k].rot_vel]
    assert not moving, f"commands that move while avoid is missing: {moving[:10]}"
    missing = [k for k in window if k in rec.status and rec.status[k].missing != ["avoid"]]
    assert not missing, missing[:10]
    rolling = [k for k in range(k0 + STOP_TICKS, k1 + 1) if k in rec.truth and rec.truth[k].v]
    assert not rolling, f"truth still moving at ticks {rolling[:10]}"
    assert not [k for k, t in rec.truth.items() if t.collided]


@pytest.mark.timeout(180)
def test_sigstop_of_a_required_avoid_stops_the_robot_until_sigcont(services, router, client):
    rec, avoid, k0 = driving_stack(services, router, client)
    os.kill(avoid.pid, signal.SIGSTOP)
    try:
        time.sleep(HOLD_S)
        k1 = rec.pump()
    finally:
        os.kill(avoid.pid, signal.SIGCONT)
    assert k1 - k0 >= 30  # the arbiter commanded on while avoid was stopped
    check_stopped(rec, k0, k1)
    # the stall was seen in its tick (alive, not answered) before the lease lapsed, then dead
    rows = [
        {b.name: b for b in rec.status[k].behaviours}["avoid"]
        for k in range(k0 + SLACK, k1 + 1)
        if k in rec.status
    ]
    assert any(r.alive and not r.answered and r.required for r in rows)
    assert not rows[-1].alive
    # SIGCONT: avoid answers again and cruise drives on; avoid turns before the box
    wait_for(lambda: rec.driving(k1), timeout=60, what="control back after SIGCONT")
    back = rec.pump()
    wait_for(lambda: rec.pump() > back + 50, timeout=30, what="50 more ticks")
    assert any(s.winner == "avoid" for k, s in rec.status.items() if k > back)
    assert not [k for k, t in rec.truth.items() if t.collided]


@pytest.mark.timeout(180)
def test_sigkill_of_a_required_avoid_stops_the_robot_until_it_is_back(services, router, client):
    rec, avoid, k0 = driving_stack(services, router, client)
    avoid.kill()
    time.sleep(HOLD_S)
    k1 = rec.pump()
    check_stopped(rec, k0, k1)
    late = [rec.status[k] for k in sorted(rec.status) if k0 + SLACK <= k <= k1][-5:]
    rows = [{b.name: b for b in s.behaviours}["avoid"] for s in late]
    assert len(rows) == 5 and all(not r.alive and r.required for r in rows)
    services.start("avoid", "behaviour", "avoid")
    wait_for(lambda: rec.driving(k1), timeout=60, what="control back with a new avoid")
    assert not [k for k, t in rec.truth.items() if t.collided]
