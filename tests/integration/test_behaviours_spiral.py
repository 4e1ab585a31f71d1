"""The example user package: pip-install it, find ``spiral`` by entry point, run it as a service.

The test itself plays the simulator: it answers ``<ns>/r0/info`` and publishes one tick of
odom and sonar, then checks the spiral's desire.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from brooks import bus
from brooks.messages import Desire, RobotInfo, Sonar
from brooks.robots import PEOPLEBOT
from tests.conftest import odom_at, wait_for

ROOT = Path(__file__).resolve().parents[2]


def robot_info() -> RobotInfo:
    return PEOPLEBOT.info("r0")


@pytest.fixture(scope="module")
def installed():
    """Editable install, offline: pip when the venv has ``wheel``, else ``setup.py develop``."""
    pkg = ROOT / "examples" / "brooks-spiral"
    pip = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "--no-index",
        "-e",
        str(pkg),
    ]
    done = subprocess.run(pip, capture_output=True, text=True, timeout=120)
    if done.returncode != 0:  # setuptools' PEP 660 editable build needs the wheel package
        develop = [sys.executable, "setup.py", "-q", "develop", "--no-deps"]
        done = subprocess.run(develop, capture_output=True, text=True, timeout=120, cwd=pkg)
    assert done.returncode == 0, done.stderr


@pytest.mark.timeout(150)
def test_spiral_is_found_by_entry_point(installed):
    code = (
        "from brooks.behaviour import load_behaviour, registered;"
        "c = load_behaviour('spiral'); print(c.__module__, c.priority, 'spiral' in registered())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["brooks_spiral", "55", "True"]


@pytest.mark.timeout(150)
def test_brooks_behaviour_spiral_runs(installed, services, router, client):
    keys = router.keys
    q = bus.serve(client, keys.robot_info("r0"), lambda _req: robot_info(), name="info")
    inbox = bus.Inbox(Desire, name="test")
    sub = client.declare_subscriber(keys.desire("r0", "spiral"), inbox)
    child = services.start("spiral", "behaviour", "spiral", "--param", "speed=0.1")
    wait_for(
        lambda: "spiral" in bus.alive_names(client, keys.alive_behaviours("r0")),
        timeout=30,
        what="spiral token",
    )
    odom_pub, sonar_pub = (
        bus.publisher(client, keys.odom("r0")),
        bus.publisher(client, keys.sonar("r0")),
    )
    bus.put(odom_pub, odom_at(3))
    bus.put(sonar_pub, Sonar(robot="r0", tick=3, t=0.3, ranges=[5.0] * 16, max_range=5.0))
    _key, desire = wait_for(lambda: inbox.get(timeout=0.1), timeout=20, what="a desire")
    assert (desire.tick, desire.name, desire.priority, desire.state) == (3, "spiral", 55, "SPIRAL")
    assert desire.vel.value == pytest.approx(0.1)
    assert desire.rot_vel.value == pytest.approx(0.1 / 0.3)  # speed / start radius
    assert child.alive()
    assert child.stop() == 0  # SIGTERM: clean exit
    sub.undeclare()
    q.undeclare()
