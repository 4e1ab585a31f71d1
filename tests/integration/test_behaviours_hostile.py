"""Hostile input cannot silence the behaviours or the arbiter (real processes, lock-step).

sim (lock-step, the arena, seed 1) + avoid + cruise + `brooks arbiter --require avoid`. In
lock-step the simulator waits for the command of every tick, so "control goes on" is exact:
every tick is commanded, and a tick the arbiter or a behaviour dropped would show as a gap
(stepped only after the 2 s lock-step timeout, with no command).

Found on the old main: an Odom and a Sonar with a far-future tick silenced the arbiter and every
behaviour for good; a desire on `desire/<5,000 characters>` made the status throw every tick;
3,000 desire names grew the status to 68 KB a tick; after a reset at tick N nothing was
commanded until the new clock passed N.
"""

from __future__ import annotations

import threading

import pytest
from conftest import wait_for

from brooks import bus
from brooks.codec import encode
from brooks.messages import (
    ArbiterStatus,
    Channel,
    Command,
    Desire,
    Odom,
    Reply,
    SimControl,
    Sonar,
)
from tests.integration.test_behaviours_stack import resume, start_control

STATUS_BYTES = 8192  # a status with 32 rows is about 2.5 KB


class Recorder:
    """Commands and statuses of r0 by (epoch, tick)."""

    def __init__(self, session, keys):
        self.lock = threading.Lock()
        self.cmds: dict[tuple[int, int], Command] = {}
        self.status: dict[tuple[int, int], ArbiterStatus] = {}
        self.inbox = bus.Inbox((Command, ArbiterStatus), name="test")
        self.subs = [
            session.declare_subscriber(k, self.inbox)
            for k in (keys.cmd("r0"), keys.arbiter_status("r0"))
        ]

    def pump(self) -> tuple[int, int]:
        """File what arrived; (epoch, tick) of the newest command."""
        for _key, msg in self.inbox.drain():
            table = self.cmds if isinstance(msg, Command) else self.status
            table[(msg.epoch, msg.tick)] = msg
        return max(self.cmds, key=lambda et: et[1], default=(0, -1)) if self.cmds else (0, -1)

    def ticks(self, epoch: int) -> set[int]:
        return {k for e, k in self.cmds if e == epoch}


def forged_odom(tick: int, epoch: int) -> Odom:
    return Odom(
        robot="r0", tick=tick, t=0.0, x=0.0, y=0.0, theta=0.0, v=0.0, w=0.0,
        left_ticks=0, right_ticks=0, stall=False, epoch=epoch,
    )  # fmt: skip


def forged_sonar(tick: int, epoch: int) -> Sonar:
    return Sonar(robot="r0", tick=tick, t=0.0, ranges=[5.0] * 16, max_range=5.0, epoch=epoch)


@pytest.mark.timeout(240)
def test_forged_ticks_names_and_a_reset_do_not_stop_control(services, router, client):
    keys = router.keys
    rec = Recorder(client, keys)
    start_control(
        services, router, client, ("avoid", "cruise"), arbiter_args=("--require", "avoid")
    )
    resume(client, keys)
    wait_for(lambda: rec.pump()[1] >= 50, timeout=60, what="50 ticks")
    epoch, k0 = rec.pump()

    # forged sensor ticks: far ahead in this epoch, and a foreign epoch well into its run
    pubs = {k: bus.publisher(client, k) for k in (keys.odom("r0"), keys.sonar("r0"))}
    for tick, ep in ((2**40, epoch), (k0 + 40, epoch), (900, epoch ^ 1)):
        bus.put(pubs[keys.odom("r0")], forged_odom(tick, ep))
        bus.put(pubs[keys.sonar("r0")], forged_sonar(tick, ep))
    # hostile desire names: one far too long, 3,000 distinct ones
    names = ["x" * 5000] + [f"n{i}" for i in range(3000)]
    for name in names:
        d = Desire(robot="r0", name="n", tick=k0 + 1, t=0.0, priority=99, state="S",
                   vel=Channel(0.5), epoch=epoch)  # fmt: skip
        client.put(keys.desire("r0", name), encode(d))

    wait_for(lambda: rec.pump()[1] >= k0 + 300, timeout=120, what="300 more ticks")
    last = rec.pump()[1]
    done = rec.ticks(epoch)
    # every tick was commanded, save at most the one the forged k0 + 40 took (a duplicate of
    # a tick already resolved is not resolved twice: docs/behaviours.md)
    gaps = sorted(set(range(k0, last + 1)) - done)
    assert len(gaps) <= 1 and all(g == k0 + 40 for g in gaps), gaps[:10]
    late = [s for (e, k), s in rec.status.items() if e == epoch and k > k0 + 10]
    assert late, "the status stopped"
    assert max(len(encode(s)) for s in late) < STATUS_BYTES
    assert all(len(s.behaviours) <= 32 for s in late)
    # avoid answered throughout, save the forged tick and at most one real tick whose odom or
    # sonar the forged pair displaced in a runner's pairer (then stopped, 1 s late: bounded)
    missed = sorted(s.tick for s in late if s.missing)
    assert len(missed) <= 2 and all(k0 < k <= k0 + 40 for k in missed), missed
    assert not any(b.name.startswith("x") for s in late for b in s.behaviours)
    assert any(len(s.behaviours) == 32 for s in late)  # the hostile names did reach it
    log = "\n".join(c.log_text() for c in services.children if c.name == "arbiter")
    assert "more than 32 behaviour names" in log and "64 characters" in log

    # a reset: the new epoch's tick 0 is commanded, and every tick after it
    [reply] = bus.request(client, keys.sim_control(), SimControl(op="reset"), Reply, timeout=10)
    assert reply.ok, reply.message

    def new_run():
        rec.pump()
        return [e for e in {e for e, _ in rec.cmds} if e != epoch and len(rec.ticks(e)) >= 50]

    [new] = wait_for(new_run, timeout=60, what="50 ticks of the new run")
    ticks = rec.ticks(new)
    assert set(range(50)) <= ticks, sorted(set(range(50)) - ticks)[:10]
    assert all(rec.cmds[(new, k)].source == "arbiter" for k in range(50))
