"""Record and replay end to end: real processes over real Zenoh routers on loopback.

A lock-step ``brooks run --record`` writes an MCAP file; ``brooks replay --lockstep`` puts it
back onto a fresh router (all but the recorded mapper's own ``map/**``), where a fresh mapper
maps it while a second ``brooks record`` takes down what that mapper publishes. The replayed
mapper's map (every ``map/points`` batch and ``map/pose``, and its final snapshot) must be the
live run's, byte for byte. A timed replay feeds ``brooks run``'s recorder and metrics, and
``brooks up --record`` records a locked stack.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import UpStack, wait_for

from brooks import bus, codec
from brooks.launch.metrics import run_metrics
from brooks.launch.recorder import Recorder
from brooks.mapfile import format_map, from_flat
from brooks.messages import MapSnapshot
from brooks.recording import open_recording

ROOT = Path(__file__).resolve().parents[2]
TICKS = 100


def brooks(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """``brooks ARGS`` as a process from the checkout; its exit code and output."""
    return subprocess.run(
        [sys.executable, "-m", "brooks", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def live(tmp_path_factory) -> Path:
    """The output folder of a lock-step run of ``TICKS`` ticks, recorded (``--record``)."""
    out = tmp_path_factory.mktemp("live")
    run = brooks("run", "--ticks", str(TICKS), "--seed", "3", "--out", str(out), "--record")
    assert run.returncode == 0, run.stdout + run.stderr
    return out


def payloads(path: Path, prefix: str) -> dict[str, list[bytes]]:
    """Key -> the payloads recorded on it, in order, for the keys under ``prefix``."""
    out: dict[str, list[bytes]] = {}
    for m in open_recording(path).messages():
        if m.key.startswith(prefix):
            out.setdefault(m.key, []).append(m.payload)
    return out


@pytest.mark.timeout(120)
def test_replay_into_a_fresh_mapper_gives_the_live_map_bit_for_bit(
    live, router, services, client, tmp_path
):
    rec = open_recording(live / "recording.mcap")
    assert rec.count > TICKS * 8  # odom, sonar, truth, clock, desires, cmd, status, pose
    assert {"r0/odom", "r0/sonar", "r0/map/points", "world", "r0/info"} <= set(rec.topics)
    services.start("mapper", "mapper", "--robot", "r0")
    again = tmp_path / "replayed.mcap"
    recorder = services.start(
        "record", "record", "-o", str(again), "--keys", "*/map/**", "--progress", "0"
    )
    wait_for(
        lambda: "recorder" in bus.alive_names(client, router.keys.alive_all()),
        timeout=30,
        what="the second recorder's token",
    )
    replay = brooks(
        "replay",
        str(live / "recording.mcap"),
        "--lockstep",  # every recorded key but the mapper's own (map/**)
        *router.bus.to_args(),
        timeout=90,
    )
    assert replay.returncode == 0, replay.stderr + services.logs()
    assert f"{TICKS + 1} ticks, 0 late" in replay.stderr, replay.stderr
    assert "0 dropped" in replay.stderr

    def final_snapshot():
        snaps = bus.request(client, router.keys.map_snapshot("r0"), None, MapSnapshot)
        return snaps[0] if snaps and snaps[0].tick == TICKS else None

    snap = wait_for(final_snapshot, timeout=10, what="the fresh mapper's snapshot of the last tick")
    assert recorder.stop() == 0, recorder.log_text()  # it asks the mapper for its map, too
    live_map, replayed_map = payloads(live / "recording.mcap", "r0/map/"), payloads(again, "")
    assert set(replayed_map) == {"r0/map/points", "r0/map/lines", "r0/map/pose", "r0/map/snapshot"}
    assert len(live_map["r0/map/pose"]) == TICKS + 1
    assert len(live_map["r0/map/points"]) > 20  # a real map, not an empty one
    for key in ("r0/map/pose", "r0/map/points", "r0/map/snapshot"):
        assert replayed_map[key] == live_map[key], key  # every payload, byte for byte
    # (map/lines is not compared: when the live mapper published its lines depended on whether
    # a tick's sonar reached it before or after that tick's odometry; the final lines are in
    # the snapshot, which matches, and in the exported map)
    assert format_map(from_flat(snap.xy, snap.lines)) == (live / "map.map").read_text()


@pytest.mark.timeout(60)
def test_timed_replay_paces_filters_and_feeds_the_run_metrics(live, router, client):
    """``--speed`` keeps the recorded spacing (scaled), ``--keys`` chooses what goes out, and
    ``brooks run``'s own recorder and metrics, fed by the replay, give the live run's figures."""
    seen: list[tuple[str, float]] = []  # (key, arrival s)
    spy = client.declare_subscriber(
        router.keys.ns + "/**", lambda s: seen.append((str(s.key_expr), time.monotonic()))
    )
    rec = Recorder(client, router.keys, ["r0"], TICKS)
    rec.arm()
    sent = [m for m in open_recording(live / "recording.mcap").messages() if m.key == "r0/truth"]
    span_s = (sent[-1].log_time - sent[0].log_time) / 1e9
    out = brooks(
        "replay", str(live / "recording.mcap"), "--speed", "0.5",
        "--keys", "r0/truth,r0/odom,r0/arbiter/status", *router.bus.to_args(),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert not rec.settle(timeout=10)  # every tick's status came
    rec.finish()
    rec.close()
    spy.undeclare()
    ns = router.keys.ns
    assert {k for k, _ in seen} == {f"{ns}/r0/truth", f"{ns}/r0/odom", f"{ns}/r0/arbiter/status"}
    arrived = [t for k, t in seen if k == f"{ns}/r0/truth"]
    assert arrived[-1] - arrived[0] >= span_s / 0.5 * 0.9, (arrived[-1] - arrived[0], span_s)
    assert sorted(k for _r, k in rec.truth) == list(range(TICKS + 1))
    truth = sorted(rec.truth.values(), key=lambda t: t.tick)
    got = run_metrics(truth, list(rec.odom.values()), list(rec.status.values()), TICKS, 0.1, 1.0)
    want = json.loads((live / "metrics.json").read_text())
    for name in (
        "distance_m", "min_clearance_m", "collision_ticks", "stall_ticks",
        "behaviour_share", "ticks_without_command", "avoid_activations",
    ):  # fmt: skip
        assert got[name] == want[name], name


@pytest.mark.timeout(90)
def test_brooks_up_record_takes_a_locked_stack_from_tick_0_to_its_maps(tmp_path):
    """The recorder row logs in with the stack's credentials, is live before the lock-step
    simulator resumes, and is stopped (SIGINT to brooks up) before the mapper it asks."""
    path = tmp_path / "up.mcap"
    stack = UpStack(
        tmp_path, "--mode", "lockstep", "--behaviours", "avoid,wander", "--record", str(path)
    )
    try:

        def far_enough():
            item = stack.truth.get(timeout=0.1)
            return item is not None and item[1].tick >= 50

        wait_for(far_enough, timeout=60, what="tick 50 of the recorded stack")
    finally:
        stack.close()
    assert stack.proc.returncode == 0, stack.log_path.read_text()[-3000:]
    rec = open_recording(path)
    msgs = list(rec.messages())
    ticks = [codec.decode(m.payload).tick for m in msgs if m.key == "r0/odom"]
    assert len(ticks) > 50 and ticks == list(range(len(ticks)))  # every tick, from 0
    replies = {m.key for m in msgs if m.kind == "reply"}
    assert replies == {"world", "r0/info", "r0/map/snapshot"}
    assert rec.metadata["dropped"] == "{}"
