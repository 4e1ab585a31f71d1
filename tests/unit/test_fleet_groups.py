"""The supervisor's fleet processes (brooks/launch/groups.py) with a stand-in for the child
process: which rows share a child, what its units file says after kill, start, restart, swap
and a crash. The real processes are tests/integration/test_fleet.py's."""

from __future__ import annotations

import json
import time

import pytest

from brooks import bus
from brooks.launch import groups as groups_mod
from brooks.launch import supervisor as supervisor_mod
from brooks.launch.supervisor import Supervisor
from brooks.launch.table import StackOptions, build_table, fleet_args, fleet_unit
from brooks.procs import free_port


class FakeChild:
    """Stands in for brooks.procs.Child: records its arguments, lives until stopped."""

    made: list = []

    def __init__(self, name, args, log_path, env=None):
        self.name, self.args, self.started = name, list(args), time.monotonic()
        self.pid = 1000 + len(FakeChild.made)
        self.running = True
        self.proc = type("P", (), {"returncode": None})()
        FakeChild.made.append(self)

    def alive(self):
        return self.running

    def stopped(self):
        return False

    def stop(self, timeout=5.0):
        self.running = False
        return 0


@pytest.fixture
def sup(tmp_path, monkeypatch):
    FakeChild.made = []
    monkeypatch.setattr(groups_mod, "Child", FakeChild)
    monkeypatch.setattr(supervisor_mod, "Child", FakeChild)
    table = build_table(StackOptions(robots=3, viewer=False, layout="fleet"))
    s = Supervisor(bus.client_bus(free_port(), "tgroups"), table, tmp_path / "logs")
    s.start_all()
    return s


def units(sup, group):
    data = json.loads((sup.log_dir / f"{group}.units.json").read_text())
    return {u["robot"]: u for u in data["units"]}


def children(name):
    return [c for c in FakeChild.made if c.name == name]


def test_the_fleet_table_keeps_its_rows_and_marks_their_groups():
    table = build_table(StackOptions(robots=2, viewer=False, layout="fleet"))
    per_robot = build_table(StackOptions(robots=2, viewer=False))
    assert [s.name for s in table] == [s.name for s in per_robot]
    assert [s.args for s in table] == [s.args for s in per_robot]  # a row can run alone
    by_name = {s.name: s for s in table}
    assert by_name["sim"].group == ""
    assert by_name["follow.r1"].group == "fleet-follow" == by_name["follow"].group
    assert by_name["arbiter.r1"].group == "fleet-arbiter"
    assert by_name["mapper"].group == "fleet-mapper"
    assert fleet_args(by_name["follow.r1"]) == fleet_args(by_name["follow"])
    assert fleet_args(by_name["follow"])[:3] == ("fleet", "behaviour", "follow")
    assert "--robot" not in fleet_args(by_name["arbiter.r1"])
    assert fleet_unit(by_name["follow.r1"], 2) == {
        "robot": "r1",
        "gen": 2,
        "seed": int(by_name["follow.r1"].args[by_name["follow.r1"].args.index("--seed") + 1]),
    }
    assert not any(s.group for s in per_robot)


def test_one_child_per_role_serves_every_robot(sup):
    names = sorted(c.name for c in FakeChild.made)
    assert names == [
        "fleet-arbiter",
        "fleet-avoid",
        "fleet-follow",
        "fleet-mapper",
        "fleet-wander",
        "sim",
    ]
    assert set(units(sup, "fleet-follow")) == {"r0", "r1", "r2"}
    assert units(sup, "fleet-mapper")["r2"]["store"].endswith("mapper.r2.map")
    rows = {r.name: r for r in sup.table()}
    assert rows["follow"].pid == rows["follow.r2"].pid == children("fleet-follow")[0].pid
    assert all(r.state == "running" for r in rows.values())
    (child,) = children("fleet-follow")
    assert child.args[:3] == ["fleet", "behaviour", "follow"] and "--units" in child.args


def test_kill_start_and_restart_change_one_robots_unit_only(sup):
    (child,) = children("fleet-follow")
    assert "follow.r1 stopped" in sup.kill("follow.r1")
    assert set(units(sup, "fleet-follow")) == {"r0", "r2"} and child.running
    rows = {r.name: r for r in sup.table()}
    assert rows["follow.r1"].state == "stopped" and rows["follow.r1"].pid == 0
    assert rows["follow.r2"].state == "running"
    sup.start("follow.r1")
    assert set(units(sup, "fleet-follow")) == {"r0", "r1", "r2"}
    sup.restart("follow.r2")
    assert units(sup, "fleet-follow")["r2"]["gen"] == 1
    assert units(sup, "fleet-follow")["r0"]["gen"] == 0
    assert children("fleet-follow") == [child] and child.running  # never a new process


def test_a_row_started_with_other_parameters_runs_alone(sup):
    sup.kill("follow.r1")
    sup.start("follow.r1", {"setpoint": "0.6"})
    alone = FakeChild.made[-1]
    assert alone.name == "follow.r1" and alone.args[:2] == ["behaviour", "follow"]
    assert "setpoint=0.6" in alone.args
    assert set(units(sup, "fleet-follow")) == {"r0", "r2"}


def test_swap_starts_the_new_behaviour_for_that_robot_only(sup, monkeypatch):
    import threading

    monkeypatch.setattr(threading.Event, "wait", lambda self, timeout=None: True)

    class Sess:  # swap waits for the new behaviour's first desire on its own session
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def declare_subscriber(self, key, handler):
            return type("S", (), {"undeclare": lambda self: None})()

    monkeypatch.setattr(supervisor_mod.bus, "open_session", lambda cfg: Sess())
    message = sup.swap("follow.r2", "cruise")
    assert "swapped for cruise.r2" in message
    new = FakeChild.made[-1]
    assert new.name == "cruise.r2" and "--robot" in new.args and "r2" in new.args
    assert set(units(sup, "fleet-follow")) == {"r0", "r1"}
    assert "follow.r2" not in sup.slots and children("fleet-follow")[0].running


def test_a_crashed_fleet_child_brings_every_member_back_in_one_new_child(sup):
    sup.kill("follow.r1")
    (child,) = children("fleet-follow")
    child.running = False  # the process died
    sup.poll()
    rows = {r.name: r for r in sup.table()}
    assert rows["follow"].state == "backoff" and rows["follow.r2"].state == "backoff"
    assert rows["follow.r1"].state == "stopped"
    for slot in sup.slots.values():
        slot.restart_at = 0.0
    sup.poll()
    new = children("fleet-follow")
    assert len(new) == 2 and new[1].running
    rows = {r.name: r for r in sup.table()}
    assert rows["follow"].restarts == 1 == rows["follow.r2"].restarts
    assert rows["follow.r1"].state == "stopped"
    assert set(units(sup, "fleet-follow")) == {"r0", "r2"}
    assert units(sup, "fleet-follow")["r2"]["gen"] == 1


def test_the_child_stops_once_no_member_runs(sup):
    (child,) = children("fleet-wander")
    for name in ("wander", "wander.r1", "wander.r2"):
        sup.kill(name)
    assert not child.running
    sup.start("wander.r1")
    assert len(children("fleet-wander")) == 2
    assert set(units(sup, "fleet-wander")) == {"r1"}


def test_the_dashboard_reads_a_fleet_table_per_robot(sup):
    from brooks.viewer.robot import own_services

    sup.kill("follow.r1")
    robots = {"r0", "r1", "r2"}
    rows = sup.table()
    assert own_services("r1", rows, robots) == {
        "avoid": "running",
        "follow": "stopped",
        "wander": "running",
    }
    assert own_services("r0", rows, robots)["follow"] == "running"
    assert own_services("r2", rows, robots)["follow"] == "running"
