"""The Foxglove bridge's sinks (MCAP writer, WebSocket server) and its node's bounds, without a
bus: the MCAP is read back with the ``mcap`` reader, the node gets a stand-in session."""

from __future__ import annotations

import json
import socket

import pytest
from brooks.services.foxglove import feed, service
from brooks.services.foxglove.sinks import BindError, Sinks
from brooks.services.foxglove.translate import Translator, topics_of
from conftest import status_at, truth_at
from mcap.reader import make_reader

from brooks.keys import Keys
from brooks.messages import WorldInfo
from brooks.robots import PEOPLEBOT

WORLD = WorldInfo("arena", [0.0, 0.0, 4.0, 0.0], [], ["r0"], 0.1, "lockstep")


def bridge_into(sinks: Sinks, msgs) -> Translator:
    """What the bridge's main loop does with each message: declare, translate, send."""
    t = Translator()
    for msg in msgs:
        for topic, kind in topics_of(msg).items():
            sinks.declare(topic, kind)
        for out in t.feed("k", msg):
            sinks.log(out)
    return t


def summary(path) -> dict[str, tuple[str, str, int]]:
    """topic -> (schema name, message encoding, count)."""
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    counts = s.statistics.channel_message_counts
    return {
        ch.topic: (s.schemas[ch.schema_id].name, ch.message_encoding, counts.get(cid, 0))
        for cid, ch in s.channels.items()
    }


def test_the_mcap_holds_each_message_once_with_its_schema(tmp_path):
    path = tmp_path / "f.mcap"
    sinks = Sinks(port=None, mcap=path)
    assert sinks.url is None
    msgs = [WORLD, PEOPLEBOT.info("r0")]
    for k in range(5):
        msgs += [truth_at(k), status_at(k, [("avoid", 100)], winner="avoid")]
    bridge_into(sinks, msgs)
    sinks.close()
    assert summary(path) == {
        "/world/walls": ("foxglove.SceneUpdate", "protobuf", 1),
        "/r0/body": ("foxglove.SceneUpdate", "protobuf", 1),
        "/tf": ("foxglove.FrameTransform", "protobuf", 5),
        "/r0/truth": ("foxglove.PoseInFrame", "protobuf", 5),
        "/r0/truth/state": ("brooks.Truth", "json", 5),
        "/r0/arbiter": ("brooks.ArbiterStatus", "json", 5),
    }
    with open(path, "rb") as f:
        rows = [
            (m.log_time, json.loads(m.data))
            for _s, _c, m in make_reader(f).iter_messages(["/r0/arbiter"])
        ]
    assert [(t, r["tick"], r["winner"]) for t, r in rows] == [
        (k * 100_000_000, k, "avoid") for k in range(5)
    ]
    assert sinks.sent["/tf"] == 5


def test_a_latched_topic_is_resent_to_the_websocket_only(tmp_path):
    path = tmp_path / "f.mcap"
    sinks = Sinks(port=0, mcap=path)
    try:
        assert sinks.port > 0 and sinks.url == f"ws://127.0.0.1:{sinks.port}"
        assert sinks.app_url.endswith(f"ds.url=ws%3A%2F%2F127.0.0.1%3A{sinks.port}")
        bridge_into(sinks, [WORLD, truth_at(1)])
        assert sinks.resend() == 0  # nobody subscribed
        with sinks.lock:
            sinks.subscribed |= {"/world/walls", "/tf"}  # what _Listener.on_subscribe records
        assert sinks.resend() == 1  # the walls again; /tf is not latched
        assert sinks.resend() == 0  # once per subscription
    finally:
        sinks.close()
    assert summary(path)["/world/walls"][2] == 1  # the file never doubles it
    assert sinks.sent["/world/walls"] == 1


def test_a_taken_port_is_a_bind_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(BindError, match=f"cannot listen on 127.0.0.1:{port}"):
            Sinks(port=port)


class StubSession:
    """Enough of a Zenoh session for FoxgloveNode: subscriptions are recorded, never fed."""

    def __init__(self):
        self.keys: list[str] = []

    def declare_subscriber(self, key, handler):
        self.keys.append(key)
        return self

    def undeclare(self):
        pass


def test_robots_are_bounded_before_and_after_the_world_is_known():
    session = StubSession()
    fox = feed.FoxgloveNode(session, Keys("ns"))
    assert "ns/*/truth" in session.keys and "ns/clock" in session.keys
    assert all(fox.admit(f"r{i}") for i in range(feed.MAX_UNLISTED))
    assert not fox.admit("one-too-many") and fox.unknown == 1
    assert fox.admit("r3")  # known ones stay
    fox.robots, fox.listed = {"r0"}, True  # what poll() does with the world's list
    assert fox.admit("r0") and not fox.admit("r3") and fox.unknown == 2


def test_a_full_queue_drops_and_counts():
    fox = feed.FoxgloveNode(StubSession(), Keys("ns"))
    for i in range(feed.QUEUE_MAX + 3):
        fox.put("k", i)
    assert fox.dropped == 3 and fox.queue.qsize() == feed.QUEUE_MAX


def test_the_summary_names_each_kind_of_drop(tmp_path):
    fox = feed.FoxgloveNode(StubSession(), Keys("ns"))
    fox.inboxes[1].reject("ns/r0/truth", "bad")
    fox.unknown = 4
    sinks = Sinks(port=None, mcap=tmp_path / "f.mcap")
    bridge = service.Bridge(fox, Translator(), sinks)
    bridge.handle("ns/r0/sonar", service.messages.Sonar("r0", 1, 0.1, [1.0] * 16, 5.0))
    bridge.handle("ns/r0/truth", truth_at(1))
    sinks.close()
    assert bridge.summary() == (
        "2 messages in, 3 out on 3 topics; dropped: rejected 1, unknown_robot 4, sonar_no_info 1"
    )


@pytest.mark.parametrize(
    "argv, why",
    [
        (["--no-server"], "--no-server needs --mcap"),
        (["--mcap", "/nonexistent-folder/x.mcap"], "no folder"),
        (["--port", "65536"], "must be in [0, 65535]"),
        (["--cloud-period", "-1"], "must be in [0, 3600]"),
    ],
)
def test_bad_flags_exit_2_before_anything_starts(argv, why, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        service.cli(argv)
    assert exc.value.code == 2 and why in capsys.readouterr().err


def test_an_mcap_path_that_is_a_folder_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        service.cli(["--mcap", str(tmp_path)])
    assert exc.value.code == 2 and "is a folder" in capsys.readouterr().err


def test_a_new_run_asks_the_world_and_the_infos_again():
    fox = feed.FoxgloveNode(StubSession(), Keys("ns"))
    k = fox.keys
    fox.robots = {"r0"}
    fox.answered = {k.world(), k.robot_info("r0"), k.map_snapshot("r0")}
    fox.new_run(5)
    fox.new_run(5)
    assert len(fox.answered) == 3  # the same run
    fox.new_run(6)  # a reset or another simulator: its world may differ
    assert fox.answered == {k.map_snapshot("r0")}  # the mapper keeps its map over a reset


def test_a_message_the_bridge_chokes_on_is_counted_not_fatal(tmp_path, monkeypatch):
    fox = feed.FoxgloveNode(StubSession(), Keys("ns"))
    sinks = Sinks(port=None, mcap=tmp_path / "f.mcap")
    bridge = service.Bridge(fox, Translator(), sinks)

    def broken(key, msg):
        raise ValueError("the SDK refused it")

    monkeypatch.setattr(bridge.translator, "feed", broken)
    bridge.guarded("ns/r0/truth", truth_at(1))
    monkeypatch.undo()
    bridge.guarded("ns/r0/truth", truth_at(2))
    sinks.close()
    assert bridge.failed == 1 and sinks.sent["/r0/truth"] == 1
    assert "failed 1" in bridge.summary()
