"""Service table, scenario files, checks and run metrics, called directly."""

from __future__ import annotations

from pathlib import Path

import pytest

from brooks.messages import ArbiterStatus, BehaviourStatus, Command, Odom, Truth
from services.supervisor.metrics import run_metrics
from services.supervisor.scenario import ScenarioError, evaluate, load_scenario
from services.supervisor.table import StackOptions, build_table

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.toml"))


def test_default_table_is_the_seed_stack():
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

    from services.supervisor.metrics import orbit_deg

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
