"""Service table, scenario files, checks and run metrics, called directly."""

from __future__ import annotations

from pathlib import Path

import pytest

from brooks.launch.metrics import run_metrics
from brooks.launch.scenario import ScenarioError, evaluate, load_scenario
from brooks.launch.table import StackOptions, build_table
from brooks.messages import ArbiterStatus, BehaviourStatus, Command, Odom, Truth

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.toml"))


def test_default_table_is_the_report_stack():
    names = [s.name for s in build_table(StackOptions())]
    assert names == ["sim", "mapper", "avoid", "follow", "wander", "arbiter", "viewer"]


def test_multi_robot_table_scopes_names_and_seeds():
    table = build_table(StackOptions(robots=2, viewer=False, behaviours=("avoid",)))
    names = [s.name for s in table]
    assert names == ["sim", "mapper", "avoid", "arbiter", "mapper.r1", "avoid.r1", "arbiter.r1"]
    avoid_r1 = table[5]
    assert avoid_r1.args[:6] == ("behaviour", "avoid", "--name", "avoid", "--robot", "r1")
    seeds = [s.args[s.args.index("--seed") + 1] for s in table if s.kind == "behaviour"]
    assert len(set(seeds)) == len(seeds)


def test_table_carries_params_and_start():
    opts = StackOptions(params={"follow": {"setpoint": "0.6"}}, start=(1.0, 2.0, 0.5))
    table = {s.name: s for s in build_table(opts)}
    assert "setpoint=0.6" in table["follow"].args
    assert "1.0,2.0,0.5" in table["sim"].args


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_shipped_scenario_loads(path):
    sc = load_scenario(path)
    assert sc.ticks > 0 and sc.options.mode == "lockstep" and sc.expect


def test_scenario_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("map = 'arena'\nspeeed = 2\n")
    with pytest.raises(ScenarioError, match="bad.toml: unknown keys"):
        load_scenario(bad)
    bad.write_text("map = \n")
    with pytest.raises(ScenarioError, match="bad.toml"):
        load_scenario(bad)
    bad.write_text("[expect]\nmin_clearance_m = 'about 1'\n")
    with pytest.raises(ScenarioError, match="OP VALUE"):
        load_scenario(bad)


def test_checks():
    metrics = {"a": 1.0, "share": {"avoid": 0.2}, "state": "TURN_LEFT"}
    rows = evaluate(
        metrics, {"a": ">= 1", "share.avoid": "> 0.5", "state": "== TURN_LEFT", "missing": "> 0"}
    )
    assert [r["ok"] for r in rows] == [True, False, True, False]


def _truth(tick, x, clearance, collided=False):
    return Truth("r0", tick, tick * 0.1, x, 0.0, 0.0, 0.1, 0.0, clearance, collided)


def _status(tick, winner, follow_state="IDLE"):
    cmd = Command("r0", tick, tick * 0.1, 0.0)
    rows = [
        BehaviourStatus(
            "avoid",
            70,
            "TURN_LEFT" if winner == "avoid" else "IDLE",
            True,
            True,
            winner == "avoid",
            False,
        ),
        BehaviourStatus("follow", 60, follow_state, True, True, True, winner == "avoid"),
    ]
    return ArbiterStatus("r0", tick, tick * 0.1, winner, rows, cmd)


def test_run_metrics_by_hand():
    truth = [
        _truth(0, 0.0, 1.0),
        _truth(1, 0.1, 0.6),
        _truth(2, 0.3, 0.2, True),
        _truth(3, 0.3, 0.4),
    ]
    odom = [Odom("r0", k, 0.1 * k, 0, 0, 0, 0, 0, 0, 0, k == 2) for k in range(4)]
    status = [
        _status(0, "follow", "FOLLOW"),
        _status(1, "follow", "FOLLOW"),
        _status(2, "avoid"),
        _status(3, "follow", "IDLE"),
    ]
    m = run_metrics(truth, odom, status, ticks=3, dt=0.1, wall_time_s=0.5)
    assert m["ticks"] == 3 and m["sim_time_s"] == pytest.approx(0.3)
    assert m["min_clearance_m"] == 0.2
    assert m["collision_ticks"] == 1 and m["stall_ticks"] == 1
    assert m["distance_m"] == pytest.approx(0.3)
    assert m["behaviour_share"] == {"avoid": 0.25, "follow": 0.75, "none": 0.0}
    assert m["avoid_activations"] == 1 and m["avoid_first_state"] == "TURN_LEFT"
    # follow errors |1.0-0.5| and |0.6-0.5| on the two FOLLOW ticks it won
    assert m["follow_ticks"] == 2
    assert m["follow_error_mean_m"] == pytest.approx(0.3)


def test_orbit_deg_counts_laps_round_the_centroid():
    import math

    import numpy as np

    from brooks.launch.metrics import orbit_deg

    def track(points):
        return [
            Truth("r0", k, 0.1 * k, x, y, 0.0, 0.1, 0.0, 0.5, False)
            for k, (x, y) in enumerate(points)
        ]

    lap = [(math.cos(a), math.sin(a)) for a in np.linspace(0, 4 * math.pi, 401)]  # 2 laps CCW
    assert orbit_deg(track(lap)) == pytest.approx(720.0, abs=1.0)
    assert orbit_deg(track([(x, -y) for x, y in lap])) == pytest.approx(-720.0, abs=1.0)
    line = [(0.01 * k, 0.002 * k) for k in range(100)]  # straight on: at most half a turn
    assert abs(orbit_deg(track(line))) <= 180.0 + 1e-6
    assert orbit_deg(track(line[:1])) is None


# --- issue 9: a supervisor that never falls over a request (no bus needed: nothing is spawned) --


def _supervisor(tmp_path, table=None, robots=1):
    from brooks import bus
    from brooks.launch.supervisor import Supervisor
    from brooks.procs import free_port

    table = table or build_table(StackOptions(robots=robots, viewer=False))
    return Supervisor(bus.client_bus(free_port(), "tparts"), table, tmp_path / "logs")


def _ask(sup, op, name="", impl=""):
    """One request; for ``start``, ``impl`` holds its parameters, one ``KEY=VALUE`` a line."""
    from brooks.messages import SupervisorRequest

    if op == "start":
        params = [line for line in impl.split("\n") if line]
        return sup.handle(SupervisorRequest(op=op, name=name, params=params))
    return sup.handle(SupervisorRequest(op=op, name=name, impl=impl))


@pytest.mark.parametrize(
    "op,name,impl,why",
    [
        ("start", "avoid." + "r" * 300, "", "too long"),
        ("start", "avoid./../../../../outside", "", "letters, digits"),
        ("kill", "../../etc/passwd", "", "letters, digits"),
        ("start", "wander.r7", "", "no robot 'r7'"),
        ("start", "wander.r0", "", "no suffix"),
        ("start", "nosuch", "", "'nosuch' is not a registered behaviour"),
        ("restart", "", "", "service name ''"),
        ("swap", "follow", "rm -rf /", "not a registered behaviour"),
        ("swap", "follow", "x" * 4000, "not a registered behaviour"),
        ("swap", "sim", "cruise", "not a behaviour"),
        ("start", "follow", "setpoint", "expected KEY=VALUE"),
        ("start", "follow", "__class__=1\n" * 20, "at most 16"),
        ("x" * 4000, "", "", "unknown op"),
    ],
)
def test_bad_requests_are_refused_not_raised(tmp_path, op, name, impl, why):
    sup = _supervisor(tmp_path, robots=2)
    before = dict(sup.slots)
    reply = _ask(sup, op, name, impl)
    assert not reply.ok and why in reply.message
    assert len(reply.message) <= 200
    assert reply.message.count("'") % 2 == 0, reply.message  # balanced quotes
    assert sup.slots == before and all(s.child is None for s in sup.slots.values())
    assert not list(tmp_path.rglob("*.log"))
    assert not (tmp_path / "logs" / f"{name}.log").resolve().exists()  # nor outside the folder


def test_start_refuses_parameters_the_behaviour_refuses(tmp_path):
    sup = _supervisor(tmp_path)
    sup.slots["follow"].state = "stopped"
    reply = _ask(sup, "start", "follow", "no_such_knob=3")
    assert not reply.ok and "follow: bad parameters" in reply.message
    assert sup.slots["follow"].child is None
    reply = _ask(sup, "start", "sim", "seed=3")
    assert not reply.ok and "only behaviours take --param" in reply.message


def test_swap_of_a_required_behaviour_is_refused(tmp_path, monkeypatch):
    from brooks.behaviour import load_behaviour

    monkeypatch.setattr(load_behaviour("avoid"), "required", True, raising=False)
    table = build_table(StackOptions(viewer=False))
    assert table[-1].args[-2:] == ("--require", "avoid")
    sup = _supervisor(tmp_path, table)
    reply = _ask(sup, "swap", "avoid", "cruise")
    assert not reply.ok and "required" in reply.message and "stops" in reply.message
    assert "avoid" in sup.slots and "cruise" not in sup.slots


def test_require_lists_only_required_classes(monkeypatch):
    from brooks.behaviour import load_behaviour
    from brooks.launch.table import arbiter_required

    for impl in ("avoid", "follow", "wander"):
        monkeypatch.setattr(load_behaviour(impl), "required", impl == "follow", raising=False)
    table = build_table(StackOptions(robots=2, viewer=False))
    arbiters = [s for s in table if s.kind == "arbiter"]
    assert [arbiter_required(a) for a in arbiters] == [["follow"], ["follow"]]
    monkeypatch.setattr(load_behaviour("follow"), "required", False)
    arbiters = [s for s in build_table(StackOptions(viewer=False)) if s.kind == "arbiter"]
    assert "--require" not in arbiters[0].args  # none required: the flag is left out


def test_params_round_trip_and_merge():
    from brooks.launch.table import parse_params, spec_params, with_params

    assert parse_params(["setpoint=0.6", "side=left"]) == {"setpoint": "0.6", "side": "left"}
    spec = build_table(StackOptions(params={"follow": {"setpoint": "0.5", "gain": "2"}}))[3]
    assert spec.name == "follow"
    merged = with_params(spec, {"setpoint": "0.7"})
    assert spec_params(merged) == {"gain": "2", "setpoint": "0.7"}
    assert merged.args[: len(merged.args) - 4] == tuple(
        a for a in spec.args if a != "--param" and "=" not in a
    )
    for bad in ("k=" + "v" * 201, "k=a\tb", "1x=2", "=3"):
        with pytest.raises(ValueError):
            parse_params([bad])


def test_process_names_are_the_liveliness_tokens():
    from brooks.launch.table import process_name

    table = build_table(StackOptions(robots=2))
    names = [process_name(s) for s in table]
    assert names == [
        "sim",
        "mapper.r0",
        "avoid.r0",
        "follow.r0",
        "wander.r0",
        "arbiter.r0",
        "mapper.r1",
        "avoid.r1",
        "follow.r1",
        "wander.r1",
        "arbiter.r1",
        "viewer",
    ]


def test_proc_state_sees_a_stopped_process():
    import signal
    import subprocess
    import time

    from brooks.procs import proc_state

    proc = subprocess.Popen(["sleep", "30"])
    try:
        time.sleep(0.1)
        assert proc_state(proc.pid) in ("S", "R")
        proc.send_signal(signal.SIGSTOP)
        deadline = time.monotonic() + 5
        while proc_state(proc.pid) != "T" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert proc_state(proc.pid) == "T"
        proc.send_signal(signal.SIGCONT)
        while proc_state(proc.pid) == "T" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert proc_state(proc.pid) in ("S", "R")
    finally:
        proc.kill()
        proc.wait()
    assert proc_state(proc.pid) == ""  # reaped: no such process


def test_a_huge_table_is_cut_to_fit_the_reply_limit(tmp_path):
    from brooks.codec import decode, encode
    from brooks.messages import SupervisorReply

    sup = _supervisor(tmp_path, robots=200)
    reply = _ask(sup, "list")
    assert reply.ok
    decode(encode(reply), SupervisorReply)  # within the limit the client checks
    assert len(reply.services) > 500


def test_behaviour_seeds_are_behaviour_seed_of_robot_and_slot():
    from brooks.behaviour import behaviour_seed

    table = build_table(StackOptions(robots=2, seed=3, viewer=False, mapper=False))
    seeds = [int(s.args[s.args.index("--seed") + 1]) for s in table if s.kind == "behaviour"]
    assert seeds == [behaviour_seed(3, i, j) for i in range(2) for j in range(3)]
    assert seeds[:3] == [3000, 3001, 3002]  # the distributed formula, kept: traces unchanged


def test_parameters_a_class_refuses_exit_2_before_anything_starts(capsys):
    import argparse

    from brooks.launch.up import add_stack_args, options_from_args

    parser = argparse.ArgumentParser(prog="brooks run")
    add_stack_args(parser)
    args = parser.parse_args([])
    good = StackOptions(params={"follow": {"setpoint": "0.6"}}, viewer=False)
    assert options_from_args(args, parser, good).params == good.params
    bad = StackOptions(params={"follow": {"no_such_knob": "3"}}, viewer=False)
    with pytest.raises(SystemExit) as exc:
        options_from_args(args, parser, bad)
    assert exc.value.code == 2
    assert "follow: bad parameters" in capsys.readouterr().err


def test_the_follow_error_is_scored_against_the_scenarios_set_point_or_edges():
    from brooks.edges import SET_POINT
    from brooks.launch.run import follow_set_point

    assert follow_set_point(StackOptions()) == SET_POINT
    assert follow_set_point(StackOptions(params={"follow": {"setpoint": "0.6"}})) == 0.6
