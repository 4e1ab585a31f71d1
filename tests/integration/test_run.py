"""`brooks run` end to end: real processes over its own embedded router, lock-step, fixed seeds.

The honest-run tests stall a service on purpose with a scenario's fault event (``sigstop``: the
run sends SIGSTOP to the process at that run step and excuses nothing) and check that the run
notices: exit status 1, one line naming the service and the tick, the counters in metrics.json.
"""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

from brooks.launch.recorder import TRACE_COLUMNS
from tests.conftest import corpus_map

ROOT = Path(__file__).resolve().parents[2]
METRIC_KEYS = {
    "ticks",
    "sim_time_s",
    "wall_time_s",
    "min_clearance_m",
    "collision_ticks",
    "distance_m",
    "stall_ticks",
    "behaviour_share",
    "follow_error_mean_m",
    "follow_error_p95_m",
    "avoid_activations",
}


def brooks_run(out: Path, *args: str, timeout: float = 600) -> tuple[int, dict, str]:
    proc = subprocess.run(
        [sys.executable, "-m", "brooks", "run", "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    metrics_path = out / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    return proc.returncode, metrics, proc.stdout + proc.stderr


@pytest.mark.timeout(300)
def test_same_seed_same_trace(tmp_path):
    args = ("--map", "arena", "--ticks", "300", "--seed", "7", "--mode", "lockstep")
    code_a, metrics, log_a = brooks_run(tmp_path / "a", *args)
    code_b, metrics_b, log_b = brooks_run(tmp_path / "b", *args)
    assert code_a == 0 and code_b == 0, log_a + log_b
    assert METRIC_KEYS <= set(metrics)
    assert metrics["ticks"] == 300 and metrics["sim_time_s"] == pytest.approx(30.0)
    trace_a = (tmp_path / "a" / "trace.csv").read_text()
    assert trace_a.count("\n") == 302  # header + ticks 0..300
    assert trace_a == (tmp_path / "b" / "trace.csv").read_text()  # poses, winners, commands
    rows = list(csv.DictReader(trace_a.splitlines()))
    assert list(rows[0])[:15] == list(TRACE_COLUMNS)
    assert {"avoid.state", "follow.answered", "wander.state"} <= set(rows[0])
    # every tick's odometry and status is in, the last ones too (they were in transit once)
    assert all(r["odom_x"] and r["cmd_v"] and r["follow.answered"] == "1" for r in rows), rows[-1]
    assert {r["winner"] for r in rows} <= {"avoid", "follow", "wander", ""}
    for log in (log_a, log_b):  # the summary, after the JSON line
        assert "run: 300 ticks (30.0 s simulated" in log and "least clearance" in log, log
    with Image.open(tmp_path / "a" / "run.png") as png:  # the run's figure
        assert png.format == "PNG" and png.size[0] > 1000
    assert metrics["distance_m"] > 0.5  # the robot did drive
    # the whole result repeats, the map included (the run ends on exactly tick 300)
    assert metrics["map_points"] > 100
    del metrics["wall_time_s"], metrics_b["wall_time_s"]
    assert metrics == metrics_b
    assert (tmp_path / "a" / "run.png").read_bytes() == (tmp_path / "b" / "run.png").read_bytes()


@pytest.mark.timeout(900)
@pytest.mark.parametrize(
    "world",
    ["arena", "triangle.map", "ActivMediaLab.map", "office.map"],
    ids=["arena", "triangle", "ActivMediaLab", "office"],
)
def test_ten_simulated_minutes_without_a_scrape(tmp_path, world):
    """All behaviours, 6,000 ticks: clearance >= 0.10 m, no collision, every behaviour wins."""
    world = world if world == "arena" else str(corpus_map(world))
    code, m, log = brooks_run(
        tmp_path / "out", "--map", world, "--ticks", "6000", "--seed", "1", "--no-mapper"
    )
    assert code == 0, log
    assert m["min_clearance_m"] >= 0.10, m
    assert m["collision_ticks"] == 0, m
    for name in ("avoid", "follow", "wander"):
        assert m["behaviour_share"].get(name, 0) > 0, (name, m["behaviour_share"])


SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


@pytest.mark.timeout(600)
@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda p: p.stem)
def test_seed_experiments(tmp_path, scenario):
    """Each scenario's own [expect] checks hold (brooks run exits 1 when one fails)."""
    code, m, log = brooks_run(tmp_path / "out", str(scenario))
    assert m.get("checks"), log
    failed = [c for c in m["checks"] if not c["ok"]]
    assert code == 0 and not failed, (failed, log[-3000:])


COUNTERS = ("ticks_without_command", "ticks_missing_required", "ticks_late", "service_restarts")


def fault_lines(log: str) -> list[tuple[int, str]]:
    """(tick, rest of line) of every ``brooks run: fault at tick K: SERVICE ...`` line."""
    return [
        (int(m.group(1)), m.group(2))
        for m in re.finditer(r"^brooks run: fault at tick (\d+): (.*)$", log, re.MULTILINE)
    ]


def stall_scenario(tmp_path: Path, service: str, tick: int = 1000, ticks: int = 2000) -> Path:
    path = tmp_path / f"stall_{service}.toml"
    path.write_text(
        f'mode = "lockstep"\nticks = {ticks}\nseed = 1\n'
        f'[[events]]\ntick = {tick}\nop = "sigstop"\nname = "{service}"\n'
    )
    return path


@pytest.mark.timeout(300)
def test_a_clean_run_exits_0_with_every_new_counter_0(tmp_path):
    code, m, log = brooks_run(tmp_path / "out", "--ticks", "600", "--seed", "3")
    assert code == 0, log
    assert {k: m[k] for k in COUNTERS} == dict.fromkeys(COUNTERS, 0), log
    assert m["faults"] == [] and m["events"] == [] and fault_lines(log) == []
    assert m["ticks_recorded"] == 601 and m["behaviour_share"]["none"] < 1.0


@pytest.mark.timeout(300)
def test_follow_stalled_mid_run_fails_the_run(tmp_path):
    """SIGSTOP of follow at tick 1000 of 2000 (lock-step): today's main finished with exit 0
    and follow's share quietly down; now exit 1 and a line naming follow at tick >= 1000."""
    code, m, log = brooks_run(tmp_path / "out", str(stall_scenario(tmp_path, "follow")))
    assert code == 1, log
    lines = fault_lines(log)
    follow = [(k, text) for k, text in lines if text.startswith("follow ")]
    assert follow, log
    assert all(k >= 1000 for k, _ in lines), lines  # nothing before the stall
    assert m["events"][0]["op"] == "sigstop" and m["events"][0]["fired"] >= 1000
    assert m["ticks_late"] > 0 or any("stalled" in text for _, text in follow), lines
    assert m["ticks_recorded"] == 2001  # the run still went to its end


@pytest.mark.timeout(300)
def test_arbiter_stalled_mid_run_fails_and_counts_uncommanded_ticks(tmp_path):
    """SIGSTOP of the arbiter at tick 1000: today's main ran ~1,000 ticks with no controller,
    said behaviour_share.none = 0.0 and exited 0; now exit 1, ticks_without_command > 0 and
    the share of none counts those ticks."""
    code, m, log = brooks_run(tmp_path / "out", str(stall_scenario(tmp_path, "arbiter")))
    assert code == 1, log
    assert m["ticks_without_command"] > 0, m
    assert m["behaviour_share"]["none"] >= m["ticks_without_command"] / 2001 - 1e-6
    lines = fault_lines(log)
    assert any(text.startswith("arbiter ") for _, text in lines), log
    assert all(k >= 1000 for k, _ in lines), lines
    # the recorder waited for the stopped arbiter's last statuses, bounded, and says so
    assert any(
        re.match(r"recorder got no arbiter status of ticks \d+-2000 of r0 in \d", text)
        for _, text in lines
    ), lines
