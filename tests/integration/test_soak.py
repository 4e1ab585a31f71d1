"""Soak: 10,000 lock-step ticks on office.map with a kill, start or swap every 200 ticks and a
simulator reset every 2,000, through ``brooks run`` (real processes, its own router).

What must hold at the end: exit status 0 (no fault the scenario did not ask for: no restart, no
stalled or silent service, no late, uncommanded or missing-required tick outside an event's
window), 0 collision ticks, every event done, the four resets seen as new runs, and control back
after each event within the stated bound: every tick from ``done + SETTLE_TICKS`` on is commanded
(that is what "no fault" checks), and inside the windows no tick of a kill, start or swap is
uncommanded at all, and at most one of a reset (the design's "control resumes within one tick";
a reset shares its tick, so its window, with a start or a swap).

The behaviours cycle through: kill wander, start wander, swap follow -> limiter, swap limiter ->
follow, kill avoid (required: the robot stops until it is back), start avoid, kill follow,
start follow. Not cruise: with cruise at follow's priority the robot once drove straight onto the
end of a wall at a grazing angle that its sonar does not see (avoid never turned; 426 collision
ticks, docs/scenarios.md), a finding about avoid, not about the lifecycle this test is for. Wall
time is printed (``-s`` shows it); docs/scenarios.md has the measured figure.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from brooks.launch.events import SETTLE_TICKS
from tests.conftest import corpus_map

ROOT = Path(__file__).resolve().parents[2]
TICKS = 10_000
EVERY = 200
RESET_EVERY = 2_000
CYCLE = [
    ("kill", "wander", ""),
    ("start", "wander", ""),
    ("swap", "follow", "limiter"),
    ("swap", "limiter", "follow"),
    ("kill", "avoid", ""),
    ("start", "avoid", ""),
    ("kill", "follow", ""),
    ("start", "follow", ""),
]


def soak_scenario(path: Path, world: Path) -> Path:
    lines = [
        'description = "soak: a kill, start or swap every 200 ticks, a reset every 2,000"',
        f'map = "{world}"',
        'mode = "lockstep"',
        f"ticks = {TICKS}",
        "seed = 1",
        'behaviours = ["avoid", "follow", "wander"]',
    ]
    for i, tick in enumerate(range(EVERY, TICKS, EVERY)):
        op, name, impl = CYCLE[i % len(CYCLE)]
        lines += ["[[events]]", f"tick = {tick}", f'op = "{op}"', f'name = "{name}"']
        lines += [f'impl = "{impl}"'] if impl else []
        if tick % RESET_EVERY == 0:
            lines += ["[[events]]", f"tick = {tick}", 'op = "reset"']
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.timeout(1200)
def test_soak_ten_thousand_ticks_of_kills_swaps_and_resets(tmp_path):
    scenario = soak_scenario(tmp_path / "soak.toml", corpus_map("office.map"))
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "brooks", "run", str(scenario), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=1100,
        cwd=ROOT,
    )
    wall = time.monotonic() - t0
    log = proc.stdout + proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    events = m["events"]
    windows = {}  # op -> longest window [tick, done + SETTLE_TICKS], ticks
    for e in events:
        windows[e["op"]] = max(windows.get(e["op"], 0), e["done"] + SETTLE_TICKS - e["tick"] + 1)
    print(
        f"soak: {wall:.1f} s wall, {m['wall_time_s']:.1f} s from resume to tick {TICKS}; "
        f"lag max {max(e['lag'] for e in events)} ticks; longest window per op {windows}; "
        f"uncommanded in windows {sum(e['uncommanded'] for e in events)}, late "
        f"{sum(e['late'] for e in events)}; missing-required ticks {m['ticks_missing_required']}; "
        f"min clearance {m['min_clearance_m']:.3f} m; share {m['behaviour_share']}"
    )
    assert proc.returncode == 0, log[-4000:]
    assert m["faults"] == [], m["faults"]
    assert m["collision_ticks"] == 0, m["min_clearance_m"]
    assert m["ticks_recorded"] == TICKS + 1
    assert m["resets_seen"] == TICKS // RESET_EVERY - 1 + (TICKS % RESET_EVERY > 0)
    assert len(events) == len(range(EVERY, TICKS, EVERY)) + m["resets_seen"]
    assert all(e["ok"] for e in events), [e for e in events if not e["ok"]]
    assert all(0 <= e["lag"] for e in events)
    # events at one tick share one pause and one window [tick, done + SETTLE_TICKS], so each
    # reports the window's count: a swap that shares its tick with a reset (tick 4000) sees the
    # tick the reset may cost. The bound is per window: 1 with a reset in it, else 0.
    resets = {e["tick"] for e in events if e["op"] == "reset"}
    for e in events:
        bound = 1 if e["tick"] in resets else 0
        assert e["uncommanded"] <= bound, e
    assert m["service_restarts"] == 0
    # avoid is required: while the scenario has it down the arbiter commands a stop
    assert m["ticks_missing_required"] > 0
    assert "limiter" in m["behaviour_share"]  # the swaps did take effect: it was live
