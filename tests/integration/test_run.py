"""`brooks run` end to end: real processes over its own embedded router, lock-step, fixed seeds."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED_MAPS = ROOT.parent / "shared" / "maps"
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
    assert trace_a == (tmp_path / "b" / "trace.csv").read_text()
    assert metrics["distance_m"] > 0.5  # the robot did drive
    # the whole result repeats, the map included (the run ends on exactly tick 300)
    assert metrics["map_points"] > 100
    del metrics["wall_time_s"], metrics_b["wall_time_s"]
    assert metrics == metrics_b


@pytest.mark.timeout(900)
@pytest.mark.parametrize(
    "world",
    [
        "arena",
        str(SHARED_MAPS / "triangle.map"),
        str(SHARED_MAPS / "ActivMediaLab.map"),
        str(SHARED_MAPS / "office.map"),
    ],
    ids=["arena", "triangle", "ActivMediaLab", "office"],
)
def test_ten_simulated_minutes_without_a_scrape(tmp_path, world):
    """All behaviours, 6,000 ticks: clearance >= 0.10 m, no collision, every behaviour wins."""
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
