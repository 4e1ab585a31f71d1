"""``brooks.bus.open_session`` sets Zenoh's thread layout, unless the environment already has one.

Each case runs in a fresh interpreter, since Zenoh reads ``ZENOH_RUNTIME`` once per process.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from brooks.bus import RUNTIME

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = """
import os
from brooks import bus
cfg = bus.BusConfig(connect=[], listen=["tcp/127.0.0.1:0"], mode="peer")
with bus.open_session(cfg) as session:
    print(os.environ["ZENOH_RUNTIME"])
    print(len(os.listdir("/proc/self/task")))
"""


def run(env_runtime: str | None) -> tuple[str, int]:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    if env_runtime is not None:
        env["ZENOH_RUNTIME"] = env_runtime
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    runtime, threads = out.stdout.strip().splitlines()
    return runtime, int(threads)


def test_open_session_sets_the_thread_layout_and_it_takes_effect():
    runtime, threads = run(None)
    _, default_threads = run("()")  # Zenoh's own defaults
    assert runtime == RUNTIME
    assert threads < default_threads, (threads, default_threads)


def test_a_layout_in_the_environment_wins():
    mine = "(app: (worker_threads: 2))"
    runtime, _ = run(mine)
    assert runtime == mine
