"""``brooks foxglove`` over a live stack: real processes on a real Zenoh router on loopback.

A short lock-step run (sim paused at tick ``N``, the mapper, cruise and the arbiter)
bridged with ``--mcap`` and a WebSocket server on a free port. A Foxglove WebSocket client
(the ``websockets`` package, subprotocol ``foxglove.sdk.v1``: the only one foxglove-sdk 0.30
accepts; the protocol is ``foxglove.websocket.v1`` under its new name) subscribes before the run
starts and must receive every tick of the arbiter's table; the MCAP file, closed by SIGTERM,
must read back with the ``mcap`` reader with each topic's schema and the message count the run
predicts (one per tick per sim topic, one per mapper message the test heard itself). Malformed
and foreign messages put by the test are counted and dropped. No stack and a taken port: one
line, exit 1.
"""

from __future__ import annotations

import json
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import Counter

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from brooks import bus
from brooks.messages import ArbiterStatus, MapLines, MapPoints, Pose
from brooks.procs import Child, free_port
from tests.conftest import UpStack, truth_at, wait_for
from tests.integration.test_behaviours_stack import resume

N = 40
"""The sim pauses once tick N is published: ticks 0..N, N + 1 of each sim topic."""
SUBPROTOCOL = "foxglove.sdk.v1"
WANTED = ("/r0/arbiter", "/r0/truth", "/world/walls")
CRUISE_ROW = {"name": "cruise", "priority": 10, "state": "CRUISE", "alive": True, "answered": True,
              "active": True, "suppressed": False, "required": False, "report": [],
              "winner": True}  # fmt: skip


class FoxgloveClient:
    """A Foxglove WebSocket client on its own thread: subscribes to ``WANTED`` as soon as they
    are advertised and keeps every binary message by topic (and the server's time messages)."""

    def __init__(self, url: str):
        self.ws = connect(url, subprotocols=[SUBPROTOCOL, "foxglove.websocket.v1"], max_size=None)
        self.channels: dict[str, dict] = {}
        self.subs: dict[int, str] = {}  # subscription id -> topic
        self.got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in WANTED}
        self.times: list[int] = []
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    self._control(json.loads(frame))
                elif frame[0] == 1:  # message data: op, subscription id, log time, payload
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    with self.lock:
                        self.got[self.subs[sub]].append((log_time, frame[13:]))
                elif frame[0] == 2:  # time: op, ns
                    self.times.append(struct.unpack_from("<Q", frame, 1)[0])
        except Exception:  # the server went away at the end of the test
            return

    def _control(self, msg: dict) -> None:
        if msg.get("op") != "advertise":
            return
        subscribe = []
        for ch in msg["channels"]:
            self.channels[ch["topic"]] = ch
            if ch["topic"] in WANTED and ch["topic"] not in self.subs.values():
                sub_id = len(self.subs) + 1
                self.subs[sub_id] = ch["topic"]
                subscribe.append({"id": sub_id, "channelId": ch["id"]})
        if subscribe:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscribe}))

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.got[topic])

    def close(self) -> None:
        self.ws.close()


class Heard:
    """What the test itself hears of the mapper and the arbiter, by kind."""

    def __init__(self, session, keys):
        self.inbox = bus.Inbox((Pose, MapPoints, MapLines, ArbiterStatus), name="test")
        self.subs = [
            session.declare_subscriber(k, self.inbox)
            for k in (
                keys.map_pose("r0"),
                keys.map_points("r0"),
                keys.map_lines("r0"),
                keys.arbiter_status("r0"),
            )
        ]
        self.msgs: list = []

    def pump(self) -> list:
        self.msgs += [msg for _key, msg in self.inbox.drain()]
        return self.msgs

    def last_tick(self, kind: type) -> int:
        return max((m.tick for m in self.pump() if isinstance(m, kind)), default=-1)


def read_mcap(path) -> dict[str, tuple[str, int]]:
    """topic -> (schema name, message count) from the file's summary."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    return {
        ch.topic: (summary.schemas[ch.schema_id].name, counts.get(cid, 0))
        for cid, ch in summary.channels.items()
    }


def decoded(path, topic: str) -> list:
    """The messages of a protobuf topic, decoded from the file's own schema (no Brooks code)."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [m for _s, _c, _raw, m in reader.iter_decoded_messages([topic])]


def read_messages(path, topic: str) -> list[tuple[int, bytes]]:
    """(log time, payload) of every message on ``topic``, in log-time order."""
    with open(path, "rb") as f:
        return [(m.log_time, m.data) for _s, _c, m in make_reader(f).iter_messages([topic])]


@pytest.mark.timeout(90)
def test_bridge_serves_a_live_stack_and_writes_a_foxglove_mcap(router, client, services, tmp_path):
    keys = router.keys
    heard = Heard(client, keys)
    mcap = tmp_path / "run.mcap"
    services.start("sim", "sim", "--mode", "lockstep", "--map", "arena", "--seed", "1",
                   "--pause-at", str(N))  # fmt: skip
    services.start("mapper", "mapper")
    services.start("cruise", "behaviour", "cruise")  # moving, so that the mapper maps
    services.start("arbiter", "arbiter")
    fox = services.start("foxglove", "foxglove", "--port", "0", "--mcap", str(mcap),
                         "--cloud-period", "0")  # fmt: skip
    url = wait_for(
        lambda: re.search(r"ws://127\.0\.0\.1:\d+", fox.log_text()), timeout=30, what="ws url"
    ).group(0)
    wait_for(lambda: "r0: snapshot of 0 points" in fox.log_text(), timeout=30, what="snapshot")
    assert "r0: info, 16 sonars" in fox.log_text()
    wait_for(
        lambda: "arbiter" in bus.alive_names(client, keys.alive_controllers("r0")),
        timeout=30,
        what="arbiter token",
    )
    wait_for(
        lambda: "cruise" in bus.alive_names(client, keys.alive_behaviours("r0")),
        timeout=30,
        what="cruise token",
    )

    with pytest.raises(InvalidStatus):  # the old name alone is refused by foxglove-sdk 0.30
        connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=5)
    fox_client = FoxgloveClient(url)
    try:
        assert fox_client.ws.subprotocol == SUBPROTOCOL
        wait_for(lambda: len(fox_client.subs) == len(WANTED), timeout=10, what="advertised")
        # the robot's topics are advertised before their first message, with their schemas
        assert fox_client.channels["/r0/arbiter"]["encoding"] == "json"
        assert fox_client.channels["/r0/truth"]["schemaName"] == "foxglove.PoseInFrame"
        wait_for(lambda: fox_client.count("/world/walls") == 1, timeout=10, what="walls")

        resume(client, keys)
        wait_for(lambda: heard.last_tick(ArbiterStatus) == N, timeout=30, what="tick N")
        wait_for(lambda: heard.last_tick(Pose) == N, timeout=30, what="the mapper at tick N")
        wait_for(lambda: fox_client.count("/r0/arbiter") >= N + 1, timeout=20, what="ws table")
        time.sleep(0.5)  # the sim is paused: nothing more is coming
        rows = [json.loads(p) for _t, p in fox_client.got["/r0/arbiter"]]
        assert [r["tick"] for r in rows] == list(range(N + 1))
        assert all(r["robot"] == "r0" and r["winner"] == "cruise" for r in rows)
        assert all(r["behaviours"] == [dict(CRUISE_ROW)] for r in rows[1:])
        assert fox_client.count("/r0/truth") == N + 1
        assert [t for t, _p in fox_client.got["/r0/truth"]] == [k * 100_000_000 for k in
                                                                 range(N + 1)]  # fmt: skip
        assert fox_client.times and max(fox_client.times) == N * 100_000_000
    finally:
        fox_client.close()

    # malformed and foreign messages: counted and dropped, never bridged
    bad = bus.publisher(client, keys.truth("r0"))
    bad.put(b"\xc1 not msgpack")
    bus.put(bad, truth_at(N, robot="r1"))  # a robot that differs from its key
    bus.put(bus.publisher(client, keys.truth("ghost")), truth_at(N, robot="ghost"))
    wait_for(lambda: "rejected message #2" in fox.log_text(), timeout=10, what="rejects")
    time.sleep(0.3)
    assert fox.stop() == 0  # SIGTERM: the MCAP is finished, summary and index written
    log = fox.log_text()
    assert re.search(r"dropped: rejected 2, unknown_robot 1$", log, re.MULTILINE), log[-2000:]

    msgs = heard.pump()
    kinds = Counter(type(m).__name__ for m in msgs)
    batches = sum(1 for m in msgs if isinstance(m, MapPoints) and m.xy)
    assert kinds["Pose"] == N + 1 and kinds["ArbiterStatus"] == N + 1 and batches > 0
    ticks = N + 1
    expect = {
        "/tf": ("foxglove.FrameTransform", 2 * ticks),  # base_link (truth), dead_reckoned
        "/world/walls": ("foxglove.SceneUpdate", 1),  # the arena has no /world/points
        "/r0/body": ("foxglove.SceneUpdate", 1),
        "/r0/truth": ("foxglove.PoseInFrame", ticks),
        "/r0/truth/state": ("brooks.Truth", ticks),
        "/r0/odom": ("foxglove.PoseInFrame", ticks),
        "/r0/sonar": ("foxglove.SceneUpdate", ticks),
        "/r0/map/pose": ("foxglove.PoseInFrame", ticks),
        "/r0/map/points": ("foxglove.PointCloud", batches),  # --cloud-period 0: every batch
        "/r0/map/lines": ("foxglove.SceneUpdate", kinds["MapLines"]),
        "/r0/arbiter": ("brooks.ArbiterStatus", ticks),
    }
    assert read_mcap(mcap) == expect
    truth = [json.loads(p) for _t, p in read_messages(mcap, "/r0/truth/state")]
    assert [r["tick"] for r in truth] == list(range(ticks)) and truth[0]["robot"] == "r0"
    poses = decoded(mcap, "/r0/truth")
    assert [(p.pose.position.x, p.pose.position.y) for p in poses] == [
        (r["x"], r["y"]) for r in truth
    ]
    assert all(p.frame_id == "world" for p in poses)
    [walls] = decoded(mcap, "/world/walls")
    assert walls.entities[0].id == "walls" and len(walls.entities[0].lines[0].points) == 2 * 8
    sonar = decoded(mcap, "/r0/sonar")[-1].entities[0]
    assert sonar.frame_id == "r0/base_link" and len(sonar.arrows) == 16
    tf = decoded(mcap, "/tf")
    assert {t.child_frame_id for t in tf} == {"r0/base_link", "r0/dead_reckoned"}
    cloud = decoded(mcap, "/r0/map/points")[-1]
    points = sum(len(m.xy) // 2 for m in msgs if isinstance(m, MapPoints))
    assert cloud.point_stride == 12 and len(cloud.data) == 12 * points  # every point, x y z


def run_foxglove(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "brooks", "foxglove", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.timeout(60)
def test_no_stack_one_line_exit_1(tmp_path):
    started = time.monotonic()
    out = run_foxglove("--connect", f"tcp/127.0.0.1:{free_port()}", "--mcap",
                       str(tmp_path / "x.mcap"))  # fmt: skip
    assert out.returncode == 1, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no Brooks stack reachable at tcp/127.0.0.1:" in lines[0], lines
    assert time.monotonic() - started < 15
    assert not (tmp_path / "x.mcap").exists()  # nothing written


@pytest.mark.timeout(60)
def test_port_in_use_one_line_exit_1(router):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = run_foxglove("--port", str(port), *router.bus.to_args())
    assert out.returncode == 1, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot listen on 127.0.0.1:{port}" in lines[0], lines
    assert "--port" in lines[0]


def try_client(url: str) -> FoxgloveClient | None:
    try:
        return FoxgloveClient(url)
    except OSError:  # not listening yet
        return None


@pytest.mark.timeout(120)
def test_brooks_up_runs_the_bridge_as_a_row_of_a_locked_stack(tmp_path):
    """``brooks up --foxglove PORT``: the supervisor's row logs in as the viewer and serves."""
    port = free_port()
    stack = UpStack(tmp_path, "--services", "sim,foxglove", "--foxglove", str(port))
    fox_client = None
    try:
        fox_client = wait_for(
            lambda: try_client(f"ws://127.0.0.1:{port}"), timeout=60, what="the bridge"
        )
        wait_for(lambda: fox_client.count("/r0/truth") >= 5, timeout=30, what="live truth")
        wait_for(lambda: fox_client.count("/world/walls") == 1, timeout=30, what="the walls")
        wait_for(lambda: "/r0/sonar" in fox_client.channels, timeout=10, what="r0's topics")
        assert "running" in stack.table()["foxglove"]

        # a standalone bridge finds the stack's credentials as brooks ps does (the folder
        # $BROOKS_CREDENTIALS names here), and SIGTERM leaves a finished file
        mcap = tmp_path / "standalone.mcap"
        where = ["--connect", f"tcp/127.0.0.1:{stack.port}", "--namespace", stack.ns]
        alone = Child("fox", ["foxglove", "--no-server", "--mcap", str(mcap), *where],
                      tmp_path / "standalone.log")  # fmt: skip
        wait_for(lambda: "r0: info, 16 sonars" in alone.log_text(), timeout=30, what="info")
        time.sleep(1.0)
        assert alone.stop() == 0, alone.log_text()
        topics = read_mcap(mcap)
        assert topics["/world/walls"] == ("foxglove.SceneUpdate", 1)
        assert topics["/r0/truth"][1] >= 5 and topics["/r0/sonar"][1] >= 5
    finally:
        if fox_client is not None:
            fox_client.close()
        stack.close()
