"""Recordings (brooks/recording.py, brooks/mcapschema.py): exact wire bytes in MCAP, one
channel per key, a JSON Schema per message class that a reader without Brooks decodes with,
sim and receive times, and the reader's refusals (missing, truncated, foreign files)."""

from __future__ import annotations

import json

import jsonschema
import msgpack
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from brooks import codec, mcapschema
from brooks.messages import (
    ArbiterStatus,
    BehaviourStatus,
    Command,
    MapPoints,
    Odom,
    Sonar,
    WorldInfo,
)
from brooks.recording import REPLY, RecordingError, RecordingWriter, open_recording

NS = "rec"


def odom(tick: int) -> Odom:
    """r0's odometry at ``tick`` (t = tick * 0.1 s), moving along x."""
    return Odom("r0", tick, tick * 0.1, 0.01 * tick, 0.0, 0.0, 0.1, 0.0, tick, tick, False, 7)


def status(tick: int) -> ArbiterStatus:
    """r0's arbiter status at ``tick``, with a nested row and command."""
    row = BehaviourStatus("avoid", 3, "S", True, True, True, False)
    cmd = Command(robot="r0", tick=tick, t=tick * 0.1, v=0.2, epoch=7)
    return ArbiterStatus("r0", tick, tick * 0.1, "avoid", [row], cmd, epoch=7)


def write_sample(path, extra=()) -> RecordingWriter:
    """A small recording: world reply, 3 ticks of odom, sonar and status, then ``extra``
    ``(key, payload)`` items; returns the finished writer."""
    w = RecordingWriter(path, NS)
    world = WorldInfo("arena", [0.0, 0.0, 1.0, 0.0], [], ["r0"], 0.1, "lockstep")
    w.add(f"{NS}/world", codec.encode(world), 1_000, kind=REPLY)
    for k in range(3):
        w.add(f"{NS}/r0/odom", codec.encode(odom(k)), 2_000 + k)
        w.add(f"{NS}/r0/sonar", codec.encode(Sonar("r0", k, k * 0.1, [1.0, 5.0], 5.0, 7)), 2_000)
        w.add(f"{NS}/r0/arbiter/status", codec.encode(status(k)), 2_000)
    for key, payload in extra:
        w.add(key, payload, 9_000)
    w.finish()
    return w


def test_every_message_class_has_a_schema_its_encoded_messages_fit():
    classes = codec.registered()
    assert len(classes) >= 15
    for name, cls in classes.items():
        s = mcapschema.schema(cls)
        jsonschema.Draft202012Validator.check_schema(s)
        assert s["properties"]["type"] == {"const": name} and "type" in s["required"]
        assert mcapschema.class_of(mcapschema.schema_name(cls)) is cls
    samples = [odom(3), status(4), MapPoints("r0", 5, 0.5, 0, [1.0, 2.0], 7)]
    for msg in samples:
        plain = msgpack.unpackb(codec.encode(msg), raw=False)
        jsonschema.validate(plain, mcapschema.schema(type(msg)))
    s = mcapschema.schema(Odom)
    assert s["properties"]["x"]["description"].startswith("m, world frame")  # units from source
    assert s["properties"]["tick"]["minimum"] == 0
    bad = msgpack.unpackb(codec.encode(odom(1)), raw=False) | {"tick": 1.5}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, s)
    with pytest.raises(jsonschema.ValidationError):  # the codec refuses unknown fields; so does it
        jsonschema.validate(msgpack.unpackb(codec.encode(odom(1))) | {"z": 1.0}, s)


def test_a_reader_without_brooks_decodes_every_message(tmp_path):
    """Only mcap, msgpack and jsonschema: the channel names the key, the schema validates the
    decoded map, the payload is the exact encoded message."""
    path = tmp_path / "r.mcap"
    write_sample(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "brooks"
        seen = []
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "msgpack"
            assert schema.encoding == "jsonschema"
            plain = msgpack.unpackb(message.data, raw=False)
            jsonschema.validate(plain, json.loads(schema.data))
            assert schema.name == f"brooks.{plain['type']}"
            seen.append((channel.topic, plain["type"], channel.metadata["kind"]))
    assert seen[0] == (f"{NS}/world", "WorldInfo", "reply")
    assert seen.count((f"{NS}/r0/odom", "Odom", "pub")) == 3
    assert {t for t, _, _ in seen} == {f"{NS}/world", f"{NS}/r0/odom", f"{NS}/r0/sonar"} | {
        f"{NS}/r0/arbiter/status"
    }


def test_the_recording_reads_back_exactly_with_sim_and_receive_times(tmp_path):
    path = tmp_path / "r.mcap"
    w = write_sample(path)
    assert w.messages == 10 and sum(w.dropped.values()) == 0
    rec = open_recording(path)
    assert rec.namespace == NS and rec.count == 10
    assert rec.topics == {
        "world": "WorldInfo",
        "r0/odom": "Odom",
        "r0/sonar": "Sonar",
        "r0/arbiter/status": "ArbiterStatus",
    }
    got = list(rec.messages())
    assert [m.key for m in got[:4]] == ["world", "r0/odom", "r0/sonar", "r0/arbiter/status"]
    odoms = [m for m in got if m.key == "r0/odom"]
    assert [m.payload for m in odoms] == [codec.encode(odom(k)) for k in range(3)]  # exact bytes
    assert [m.publish_time for m in odoms] == [0, 100_000_000, 200_000_000]  # sim time t, ns
    logs = [m.log_time for m in got]
    assert logs == sorted(logs) and len(set(logs)) == len(logs)  # arrival order, strictly rising
    assert got[0].publish_time == got[0].log_time  # WorldInfo has no sim time: receive time
    assert list(rec.messages(("reply",)))[0].type == "WorldInfo"
    assert json.loads(rec.metadata["dropped"]) == {} and rec.metadata["messages"] == "10"


def test_malformed_payloads_are_counted_and_never_written(tmp_path):
    path = tmp_path / "r.mcap"
    bad_odom = msgpack.packb({**msgpack.unpackb(codec.encode(odom(1))), "tick": -1})
    extra = [
        (f"{NS}/r0/odom", b"\xc1 not msgpack"),
        (f"{NS}/r0/odom", bad_odom),
        (f"{NS}/r0/odom", msgpack.packb({"type": "Nope"})),
        ("elsewhere/r0/odom", codec.encode(odom(1))),
    ]
    w = write_sample(path, extra)
    assert sum(w.dropped.values()) == 4
    assert w.dropped["outside the namespace"] == 1
    assert "dropped" in w.progress() and "4 dropped" in w.progress()
    rec = open_recording(path)
    assert rec.count == 10  # none of the four went in
    assert json.loads(rec.metadata["dropped"]) == dict(w.dropped)


def test_missing_truncated_unfinished_and_foreign_files_are_refused(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        open_recording(tmp_path / "none.mcap")
    text = tmp_path / "text.mcap"
    text.write_text("hello, not MCAP\n" * 10)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        open_recording(text)
    good = tmp_path / "good.mcap"
    write_sample(good)
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    for size in (len(data) // 2, len(data) - 30, len(data) - 1):
        cut.write_bytes(data[:size])
        with pytest.raises(RecordingError, match="damaged or truncated"):
            open_recording(cut)
    unfinished = tmp_path / "unfinished.mcap"
    w = RecordingWriter(unfinished, NS)
    w.add(f"{NS}/r0/odom", codec.encode(odom(0)), 1)
    w._file.flush()  # a recorder killed before finish(): no summary, no footer
    with pytest.raises(RecordingError, match="mcap recover"):
        open_recording(unfinished)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        other = Writer(f)
        other.start(profile="ros2", library="someone else")
        sid = other.register_schema("std_msgs/String", "ros2msg", b"string data")
        cid = other.register_channel("/chatter", "cdr", sid)
        other.add_message(cid, 1, b"\x00\x01", 1)
        other.finish()
    with pytest.raises(RecordingError, match="not a Brooks recording"):
        open_recording(foreign)
