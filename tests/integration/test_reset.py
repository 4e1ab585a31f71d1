"""Control survives a new run: a reset, `brooks kill sim` + `brooks start sim`, and a crashed
simulator restarted by the supervisor. `brooks up` in lock-step, the default behaviours.

In lock-step the simulator waits for the command of every tick, so "control resumed within one
tick" is exact: the new run's commands start at its tick 0 and no tick after it lacks one (a
tick the arbiter missed would be stepped after the 2 s lock-step timeout with no command).
Found on the old main: after a reset at tick 3,220 nothing was commanded until the new clock
passed 3,220.
"""

from __future__ import annotations

import os
import signal

import pytest
from conftest import UpStack, wait_for

from brooks import bus
from brooks.messages import ArbiterStatus, Reply, SimControl


class Stack(UpStack):
    """The lock-step stack, with its commands filed by run epoch."""

    def __init__(self, tmp_path):
        super().__init__(tmp_path, "--mode", "lockstep", "--seed", "3")
        self.by_epoch: dict[int, set[int]] = {}
        self.last_status: ArbiterStatus | None = None

    def commands(self) -> dict[int, set[int]]:
        """Command ticks by epoch, everything received so far."""
        for _, c in self.cmds.drain():
            self.by_epoch.setdefault(c.epoch, set()).add(c.tick)
        return self.by_epoch

    def sim_pid(self) -> int:
        return int(self.table()["sim"][3])


@pytest.fixture
def stack(tmp_path):
    s = Stack(tmp_path)
    yield s
    s.close()


def new_run(stack: Stack, old: set[int], ticks: int = 40) -> int:
    """Wait for a run epoch not in ``old`` to reach ``ticks`` commanded ticks; check that its
    commands start at tick 0 and are contiguous; return the epoch."""

    def grown():
        fresh = {e: t for e, t in stack.commands().items() if e not in old}
        return next((e for e, t in fresh.items() if len(t) >= ticks), None)

    epoch = wait_for(grown, 90, what="commands of a new run")
    ticks_seen = sorted(stack.by_epoch[epoch])
    assert ticks_seen[0] == 0, f"the new run's first command answers tick {ticks_seen[0]}"
    gaps = [(a, b) for a, b in zip(ticks_seen, ticks_seen[1:], strict=False) if b != a + 1]
    assert not gaps, f"ticks without a command after the new run began: {gaps[:5]}"
    return epoch


def latest_rows(stack: Stack, epoch: int) -> dict[str, tuple[int, bool]]:
    """name -> (priority, answered) in the newest status of ``epoch`` received so far."""
    statuses = [s for _, s in stack.status.drain() if s.epoch == epoch]
    if statuses:
        stack.last_status = max(statuses, key=lambda s: s.tick)
    last = stack.last_status
    if last is None or last.epoch != epoch:
        return {}
    return {b.name: (b.priority, b.answered) for b in last.behaviours}


@pytest.mark.timeout(300)
def test_control_resumes_at_once_after_reset_and_simulator_restarts(stack):
    first = new_run(stack, set(), ticks=120)  # well into the run, so a stuck tick would show
    seen = {first}

    # 1. reset, as the dashboard's button sends it
    replies = bus.request(
        stack.session, stack.keys.sim_control(), SimControl(op="reset"), Reply, timeout=10
    )
    assert replies and replies[0].ok, replies
    second = new_run(stack, seen)
    seen.add(second)
    rows = latest_rows(stack, second)
    assert {"avoid", "follow", "wander"} <= {n for n, (_, answered) in rows.items() if answered}

    # restarting only the arbiter: it finds the run and every behaviour again
    stack.ctl("restart", "arbiter")
    stack.status.drain()
    wait_for(
        lambda: (
            (rows := latest_rows(stack, second)).keys() >= {"avoid", "follow", "wander"}
            and all(p > 0 and a for p, a in rows.values())
        ),
        60,
        what="every behaviour answering the restarted arbiter",
    )

    # 2. the user stops and starts the simulator
    stack.ctl("kill", "sim")
    stack.ctl("start", "sim")
    seen.add(new_run(stack, seen))

    # 3. the simulator crashes and the supervisor restarts it
    os.kill(stack.sim_pid(), signal.SIGKILL)
    seen.add(new_run(stack, seen))
    assert len(seen) == 4, "each new run has its own epoch"
