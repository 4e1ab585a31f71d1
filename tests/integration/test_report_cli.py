"""``brooks report`` end to end on one small experiment: it runs the scenario with the whole
stack (lock-step) and writes experiments.md with the claims' rows and the figure."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.timeout(300)
def test_report_on_one_scenario_writes_the_file(tmp_path):
    out = tmp_path / "docs"
    proc = subprocess.run(
        [sys.executable, "-m", "brooks", "report", "--only", "avoid_head_on", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=280,
        cwd=ROOT,
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    text = (out / "experiments.md").read_text()
    rows = [r for r in text.splitlines() if r.startswith("| ") and "`avoid_head_on`" in r]
    assert len(rows) == 3, text  # the head-on claims only
    assert any("`avoid_first_state`" in r and "| TURN_LEFT | yes |" in r for r in rows), rows
    assert "## avoid_head_on" in text and "| `collision_ticks` | `== 0` | 0 | yes |" in text
    png = out / "experiments" / "avoid_head_on.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "![avoid_head_on](experiments/avoid_head_on.png)" in text
