"""Fleet mode's per-robot dispatch and unit bookkeeping (brooks/fleet.py), called directly."""

from __future__ import annotations

import json
import os
import threading

import pytest

from brooks.fleet import (
    Dispatch,
    Reconciler,
    UnitsFile,
    UnitSource,
    check_unit,
    parse_units,
    robot_of,
    serve,
    write_units,
)


def test_robot_of_reads_the_robot_chunk_under_the_namespace():
    assert robot_of("ns", "ns/r3/odom") == "r3"
    assert robot_of("a/b", "a/b/r12/desire/follow") == "r12"
    assert robot_of("ns", "ns/clock") == ""  # not per robot
    assert robot_of("ns", "other/r3/odom") == ""
    assert robot_of("ns", "nsx/r3/odom") == ""


def test_dispatch_hands_each_message_to_its_robots_handler_only():
    d = Dispatch("ns")
    got: dict[str, list] = {"r0": [], "r1": []}
    d.add("r0", lambda k, m: got["r0"].append(m))
    d.add("r1", lambda k, m: got["r1"].append(m))
    d("ns/r0/sonar", "a")
    d("ns/r1/sonar", "b")
    d("ns/r2/sonar", "c")  # not served: ignored
    d("ns/clock", "d")
    assert got == {"r0": ["a"], "r1": ["b"]}
    assert d.ignored == 2
    d.remove("r0")
    d("ns/r0/sonar", "e")
    assert got["r0"] == ["a"] and d.ignored == 3
    d.remove("r9")  # not served: no error


def test_units_are_checked():
    assert check_unit({"robot": "r1"}) == {"robot": "r1", "gen": 0}
    assert check_unit({"robot": "r1", "seed": 7, "gen": 2})["seed"] == 7
    for bad in (
        {"robot": "a/b"},
        {"robot": "r1", "gen": -1},
        {"robot": "r1", "gen": True},
        {"robot": "r1", "seed": 1.5},
        {"robot": "r1", "what": 1},
        {"gen": 1},
        ["r1"],
    ):
        with pytest.raises(ValueError):
            check_unit(bad)
    with pytest.raises(ValueError, match="twice"):
        parse_units([{"robot": "r1"}, {"robot": "r1"}])


class Log:
    def __init__(self, fail_add=()):
        self.calls: list = []
        self.fail_add = set(fail_add)

    def add(self, unit):
        if unit["robot"] in self.fail_add:
            raise RuntimeError("no")
        self.calls.append(("add", unit["robot"], unit["gen"]))
        return object()

    def drop(self, robot, handle):
        assert handle is not None
        self.calls.append(("drop", robot))


def test_reconciler_drops_what_is_not_wanted_restarts_a_new_gen_and_adds_the_rest():
    log = Log()
    rec = Reconciler(log.add, log.drop)
    rec.apply(parse_units([{"robot": "r0"}, {"robot": "r1"}, {"robot": "r2"}]))
    assert log.calls == [("add", "r0", 0), ("add", "r1", 0), ("add", "r2", 0)]
    log.calls.clear()
    # kill r1, restart r2 (gen 1), r0 untouched
    rec.apply(parse_units([{"robot": "r0"}, {"robot": "r2", "gen": 1}]))
    assert log.calls == [("drop", "r1"), ("drop", "r2"), ("add", "r2", 1)]
    assert set(rec.units) == {"r0", "r2"}
    log.calls.clear()
    rec.close()
    assert sorted(log.calls) == [("drop", "r0"), ("drop", "r2")] and not rec.units


def test_a_unit_that_fails_to_start_is_counted_and_tried_again():
    log = Log(fail_add={"r1"})
    rec = Reconciler(log.add, log.drop)
    wanted = parse_units([{"robot": "r0"}, {"robot": "r1"}])
    rec.apply(wanted)
    assert set(rec.units) == {"r0"} and rec.failures == 1
    log.fail_add.clear()
    rec.apply(wanted)
    assert set(rec.units) == {"r0", "r1"}


def test_units_file_is_read_when_it_changes_and_a_bad_one_is_refused(tmp_path):
    path = tmp_path / "units.json"
    f = UnitsFile(path)
    assert f.poll() == {} and f.missing
    assert f.poll() is None  # still missing: no change
    write_units(path, [{"robot": "r0"}, {"robot": "r1", "seed": 5}])
    assert set(f.poll()) == {"r0", "r1"}
    assert f.poll() is None
    path.write_text("{not json")
    os.utime(path, ns=(1, 1))
    assert f.poll() is None and f.bad == 1
    path.write_text(json.dumps({"units": [{"robot": "../x"}]}))
    assert f.poll() is None and f.bad == 2
    write_units(path, [{"robot": "r2"}])
    assert set(f.poll()) == {"r2"}
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write leaves no temporary file


def test_unit_source_uses_the_flags_until_a_file_exists(tmp_path):
    flags = parse_units([{"robot": "r0"}])
    assert UnitSource(flags).poll() == flags
    src = UnitSource(flags)
    src.poll()
    assert src.poll() is None
    path = tmp_path / "u.json"
    src = UnitSource(flags, str(path))
    assert src.poll() == flags
    write_units(path, [{"robot": "r4"}])
    assert set(src.poll()) == {"r4"}


def test_serve_applies_changes_ticks_and_drops_everything_at_stop(tmp_path):
    path = tmp_path / "u.json"
    write_units(path, [{"robot": "r0"}, {"robot": "r1"}])
    log = Log()
    rec = Reconciler(log.add, log.drop)
    stop = threading.Event()
    ticks = []

    def tick():
        ticks.append(1)
        if len(ticks) == 3:
            write_units(path, [{"robot": "r1"}])
        if len(ticks) == 30:
            stop.set()

    serve(stop, UnitSource({}, str(path)), rec, period=0.005, tick=tick, poll_every=0.0)
    assert ("add", "r0", 0) in log.calls and ("drop", "r0") in log.calls
    assert log.calls[-1] == ("drop", "r1")  # dropped at stop
    assert not rec.units


def test_fleet_command_lines_refuse_bad_units_and_roles():
    from brooks.services.arbiter.fleet import cli as arbiter_cli
    from brooks.services.behaviours.fleet import cli as behaviour_cli

    from brooks.launch.fleet import cli

    assert cli(["nope"]) == 2 and cli([]) == 2
    for argv in (
        ["follow", "--unit", "{not json"],
        ["follow", "--unit", '{"robot": "a/b"}'],
        ["follow", "--unit", '{"robot": "r1"}', "--unit", '{"robot": "r1"}'],
        ["nosuch", "--unit", '{"robot": "r1"}'],
        ["follow", "--param", "no_such_knob=1"],
    ):
        with pytest.raises(SystemExit) as exc:
            behaviour_cli(argv)
        assert exc.value.code == 2, argv
    with pytest.raises(SystemExit) as exc:
        arbiter_cli(["--require", "a/b"])
    assert exc.value.code == 2
