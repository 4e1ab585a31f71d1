"""Fleet mode end to end: real processes over a real embedded router, lock-step, fixed seeds.

``brooks up --robots 3`` (the fleet layout, its default for more than one robot) runs one
process per role; a kill of one robot's follow and a swap of another robot's follow for cruise
change that robot only, while every robot is commanded on every tick. ``brooks run`` gives the
same trace.csv in both layouts.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import UpStack, wait_for

from brooks import bus
from brooks.messages import ArbiterStatus, Command

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ("r0", "r1", "r2")


class Fleet:
    """Every robot's commands and arbiter status, by robot."""

    def __init__(self, stack: UpStack):
        self.cmds = bus.Inbox(Command)
        self.status = bus.Inbox(ArbiterStatus)
        self.subs = [
            stack.session.declare_subscriber(stack.keys.cmd("*"), self.cmds),
            stack.session.declare_subscriber(stack.keys.arbiter_status("*"), self.status),
        ]
        self.ticks: dict[str, set[int]] = {r: set() for r in ROBOTS}
        self.last: dict[str, ArbiterStatus] = {}

    def pump(self) -> dict[str, set[int]]:
        for _, cmd in self.cmds.drain():
            self.ticks.setdefault(cmd.robot, set()).add(cmd.tick)
        for _, st in self.status.drain():
            old = self.last.get(st.robot)
            if old is None or st.tick >= old.tick:
                self.last[st.robot] = st
        return self.ticks

    def newest(self) -> int:
        """The newest tick every robot has a command for."""
        self.pump()
        return min(max(t, default=-1) for t in self.ticks.values())

    def alive(self, robot: str) -> set[str]:
        self.pump()
        st = self.last.get(robot)
        return {b.name for b in st.behaviours if b.alive} if st else set()

    def answered(self, robot: str) -> set[str]:
        self.pump()
        st = self.last.get(robot)
        return {b.name for b in st.behaviours if b.answered} if st else set()

    def close(self):
        for s in self.subs:
            s.undeclare()


def assert_every_tick_commanded(fleet: Fleet, since: int, until: int) -> None:
    for robot in ROBOTS:
        lacking = [k for k in range(since, until + 1) if k not in fleet.ticks[robot]]
        assert not lacking, f"{robot}: ticks without a command: {lacking[:10]}"


@pytest.fixture
def stack(tmp_path):
    s = UpStack(
        tmp_path, "--mode", "lockstep", "--seed", "3", "--robots", "3", "--lockstep-timeout", "20"
    )
    f = Fleet(s)
    yield s, f
    f.close()
    s.close()


@pytest.mark.timeout(240)
def test_fleet_kill_and_swap_of_one_robot_while_the_others_drive_on(stack):
    up, fleet = stack
    wait_for(lambda: fleet.newest() > 20, 120, what="every robot commanded")
    first = min(min(t) for t in fleet.ticks.values())
    table = up.table()
    pids = {name: row[3] for name, row in table.items()}
    # one process per role: sim, mapper, avoid, follow, wander, arbiter
    assert len(set(pids.values())) == 6, table
    assert pids["follow"] == pids["follow.r1"] == pids["follow.r2"]
    assert pids["arbiter"] == pids["arbiter.r2"] != pids["follow"]
    assert all(row[4] == "running" for row in table.values()), table

    # kill r1's follow: r1 drives on without it, r0 and r2 keep theirs, same process
    assert "follow.r1 stopped" in up.ctl("kill", "follow.r1").stdout
    table = up.table()
    assert table["follow.r1"][4] == "stopped" and table["follow.r2"][3] == pids["follow"]
    mark = fleet.newest()
    wait_for(lambda: fleet.newest() > mark + 15, 60, what="commands after the kill")
    wait_for(lambda: "follow" not in fleet.alive("r1"), 30, what="follow gone for r1")
    fleet.pump()
    assert {"avoid", "wander"} <= fleet.answered("r1")
    for robot in ("r0", "r2"):
        assert {"avoid", "follow", "wander"} <= fleet.answered(robot), fleet.last[robot]

    # swap r2's follow for cruise: a process for r2 only; r0 keeps follow in the fleet process
    out = up.ctl("swap", "follow.r2", "cruise").stdout
    assert "follow.r2 swapped for cruise.r2" in out, out
    table = up.table()
    assert "follow.r2" not in table and table["cruise.r2"][4] == "running"
    assert table["cruise.r2"][3] not in pids.values()
    assert table["follow"][3] == pids["follow"]
    mark = fleet.newest()
    wait_for(lambda: fleet.newest() > mark + 15, 60, what="commands after the swap")
    wait_for(lambda: "cruise" in fleet.answered("r2"), 30, what="cruise answering for r2")
    wait_for(lambda: "follow" not in fleet.alive("r2"), 30, what="follow gone for r2")
    assert "follow" in fleet.answered("r0") and "cruise" not in fleet.alive("r0")
    assert "follow" not in fleet.alive("r1")

    # every robot had a command on every tick, throughout; nothing restarted
    assert_every_tick_commanded(fleet, first, fleet.newest())
    table = up.table()
    assert all(row[5] == "0" for name, row in table.items()), table

    # start r1's follow again: back in the fleet process, answering
    up.ctl("start", "follow.r1")
    wait_for(lambda: "follow" in fleet.answered("r1"), 30, what="follow back for r1")
    assert up.table()["follow.r1"][3] == pids["follow"]
    assert_every_tick_commanded(fleet, first, fleet.newest())


def brooks_run(out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "brooks", "run", "--out", str(out), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=ROOT,
    )


def same_trace_both_layouts(tmp_path: Path, *args: str) -> None:
    """One layout after the other, to keep the load down: with both at once at load 30-65
    the per-robot run's recorder twice lost two ticks' samples (seen in the fleet layout
    too, docs/benchmarks.md). The simulator waits up to 20 s for a tick's commands, not 2."""
    args = (*args, "--lockstep-timeout", "20")
    runs, logs = {}, {}
    for layout in ("per-robot", "fleet"):
        runs[layout] = brooks_run(tmp_path / layout, *args, "--layout", layout)
        logs[layout] = runs[layout].communicate(timeout=200)[0]
    for layout, p in runs.items():
        assert p.returncode == 0, logs[layout]
    per, fleet = (tmp_path / layout for layout in ("per-robot", "fleet"))
    assert (fleet / "logs" / "fleet-avoid.log").exists()  # the fleet processes ran
    assert not (per / "logs" / "fleet-avoid.log").exists()
    assert (per / "logs" / "avoid.log").exists() and not (fleet / "logs" / "avoid.log").exists()
    trace = (per / "trace.csv").read_text()
    assert len(trace.splitlines()) > 100
    assert (fleet / "trace.csv").read_text() == trace
    assert (fleet / "map.map").read_bytes() == (per / "map.map").read_bytes()


@pytest.mark.timeout(300)
def test_one_robot_trace_is_the_same_in_both_layouts(tmp_path):
    same_trace_both_layouts(tmp_path, "scenarios/avoid_head_on.toml", "--ticks", "120")


@pytest.mark.timeout(300)
def test_three_robot_trace_is_the_same_in_both_layouts(tmp_path):
    same_trace_both_layouts(tmp_path, "--robots", "3", "--ticks", "60", "--seed", "5")
