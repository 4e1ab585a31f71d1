"""The stack split over two bridged Zenoh routers, each configured by ``docker/zenohd.json5``.

Two routers joined router to router stand for two machines. The config file is the one the
zenohd container loads, with only the listen port (and B's link to A) changed. The simulator,
arbiter, avoid and wander join router A. Follow and the mapper join router B, and so does the
test's own session. Lock-step must still wait for follow, whose liveliness and desires cross
the bridge; the simulator's control queryable on A answers from B; the mapper on B maps from
A's odometry and sonar.
"""

from __future__ import annotations

import json
import threading
import uuid
from pathlib import Path

import pytest
import zenoh

from brooks import bus
from brooks.launch.ready import sim_control
from brooks.messages import ArbiterStatus, Command, MapSnapshot
from brooks.procs import Child, free_port
from tests.conftest import wait_for

ZENOHD_CONFIG = Path(__file__).resolve().parents[2] / "docker" / "zenohd.json5"
TICKS = 300


def zenohd_router(port: int, connect: int | None = None) -> zenoh.Session:
    """A router session from the zenohd config file, listening on 127.0.0.1:port."""
    conf = zenoh.Config.from_file(str(ZENOHD_CONFIG))
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{connect}"]))
    return zenoh.open(conf)


@pytest.fixture
def two_routers():
    a_port, b_port = free_port(), free_port()
    a = zenohd_router(a_port)
    b = zenohd_router(b_port, connect=a_port)
    yield a_port, b_port, a
    b.close()
    a.close()


@pytest.mark.timeout(180)
def test_control_loop_across_two_zenohd_configured_routers(two_routers, tmp_path):
    a_port, b_port, router_a = two_routers
    ns = f"t{uuid.uuid4().hex[:8]}"
    on_a, on_b = bus.client_bus(a_port, ns), bus.client_bus(b_port, ns)
    keys = on_a.keys
    children = []

    def start(name: str, where: bus.BusConfig, *args: str) -> None:
        children.append(Child(name, [*args, *where.to_args()], tmp_path / f"{name}.log"))

    try:
        start("sim", on_a, "sim", "--mode", "lockstep", "--map", "arena", "--seed", "1")
        start("arbiter", on_a, "arbiter")
        for name, where in (("avoid", on_a), ("wander", on_a), ("follow", on_b)):
            start(name, where, "behaviour", name, "--seed", "1")
        start("mapper", on_b, "mapper")
        with bus.open_session(on_b) as client:
            statuses: dict[int, ArbiterStatus] = {}
            cmds: dict[int, Command] = {}
            lock = threading.Lock()

            def keep(_key, msg):
                with lock:
                    (cmds if isinstance(msg, Command) else statuses)[msg.tick] = msg

            inbox = bus.Inbox((Command, ArbiterStatus), name="test", on_message=keep)
            subs = [
                client.declare_subscriber(k, inbox)
                for k in (keys.cmd("r0"), keys.arbiter_status("r0"))
            ]
            everyone = {"avoid", "follow", "wander"}
            # router A's own view is what the arbiter sees: follow's token must have crossed
            wait_for(
                lambda: bus.alive_names(router_a, keys.alive_behaviours("r0")) >= everyone,
                timeout=60,
                what="every behaviour's token on router A",
            )
            wait_for(
                lambda: (
                    {"sim", "arbiter.r0", "mapper.r0"} <= bus.alive_names(client, keys.alive_all())
                ),
                timeout=60,
                what="sim, arbiter and mapper tokens seen from router B",
            )
            wait_for(
                lambda: sim_control(client, keys, "resume", timeout=2.0), timeout=30, what="resume"
            )
            wait_for(lambda: len(cmds) > TICKS, timeout=120, what=f"{TICKS} ticks of commands")
            snap = wait_for(
                lambda: next(
                    iter(bus.request(client, keys.map_snapshot("r0"), None, MapSnapshot)), None
                ),
                timeout=30,
                what="the mapper's snapshot",
            )
            for sub in subs:
                sub.undeclare()
        with lock:
            assert set(range(TICKS)) <= set(cmds), "a tick went without a command"
            answered = [
                k
                for k in range(TICKS)
                if k in statuses
                and {b.name for b in statuses[k].behaviours if b.answered} == everyone
            ]
        assert answered == list(range(TICKS)), (
            f"ticks where not every behaviour answered: {TICKS - len(answered)}"
        )
        assert len(snap.xy) > 0, "the mapper on router B mapped nothing"
        assert {s.winner for s in statuses.values()} - {""}, "no behaviour ever won"
    finally:
        for child in reversed(children):
            child.stop()
