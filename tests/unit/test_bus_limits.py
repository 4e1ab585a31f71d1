"""Zenoh limits in every Brooks process (``brooks.bus.LIMITS``) and what they bound.

The first tests read the generated config. The last two run ``bench/bench_sessions.py``: plain
zenoh-python processes over loopback (a router, receivers with Brooks' config and thread layout,
senders with Zenoh's defaults, as an outside process would have). With Zenoh's defaults each
sending process costs every receiver about 19 MB of RSS for ever (shared-memory pools that are
mapped and never unmapped), and a 10 MiB message is delivered; with Brooks' limits neither.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from brooks import bus

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench" / "bench_sessions.py"


def setting(conf, key: str):
    return json.loads(conf.get_json(key))


def test_every_kind_of_process_gets_the_limits():
    for b in (bus.router_bus(7447), bus.client_bus(7447), bus.peer_bus(7447)):
        conf = bus.zenoh_config(b)
        assert setting(conf, "transport/shared_memory/enabled") is False, b.mode
        assert setting(conf, "transport/link/rx/max_message_size") == bus.MAX_MESSAGE, b.mode


def test_every_brooks_message_fits_and_zenohs_default_is_lowered():
    import zenoh

    from brooks import messages  # noqa: F401  (registers the classes)
    from brooks.codec import max_bytes, registered

    assert bus.MAX_MESSAGE < setting(zenoh.Config(), "transport/link/rx/max_message_size")
    classes = registered()
    assert "MapLines" in classes and max_bytes(classes["MapLines"]) == 8 << 20
    for name, cls in classes.items():
        assert max_bytes(cls) + (64 << 10) <= bus.MAX_MESSAGE, name


def test_an_override_still_wins():
    b = bus.client_bus(7447)
    b.overrides["transport/shared_memory/enabled"] = "true"
    assert setting(bus.zenoh_config(b), "transport/shared_memory/enabled") is True


def bench(*args: str) -> dict:
    out = subprocess.run(
        [sys.executable, str(BENCH), *args, "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_new_sending_sessions_do_not_grow_a_receiver():
    """20 sending processes, 5 x 1 MiB each: the subscriber and the router stay within 1 MB
    per session (Zenoh's defaults: about 19 MB per session, docs/protocol.md "Zenoh limits")."""
    r = bench("sessions", "--config", "brooks", "--n", "20", "--msgs", "5", "--size", "1048576")
    # The data did flow (over TCP, not SHM). Not all of it: a Brooks router sometimes stalls
    # 5 s on 1 MiB messages and drops the subscriber's session (docs/protocol.md).
    assert r["received"] >= r["sent"] // 2, r
    assert r["sub_growth_per_session_mb"] < 1.0, r
    assert r["router_growth_per_session_mb"] < 1.0, r
    assert r["sub_mb"][-1] - r["sub_mb"][0] < 20.0, r  # less than one default session's cost


def test_an_oversized_message_is_dropped_and_the_bus_goes_on():
    """Two 10 MiB puts on r0/odom: no behaviour receives them, its session is kept, and the
    heartbeat beside them never pauses for a second (it paused 5 s with Zenoh's defaults)."""
    r = bench("stall", "--config", "brooks", "--count", "2", "--size", str(10 << 20), "--wait", "6")
    assert r["odom_received"] == 0, r
    assert not r["behaviour_token_lost"], r
    assert r["max_gap_s"] < 1.0, r
