"""``brooks record`` and ``brooks replay`` without a stack: flags (exit 2), files (exit 2 or 1
as docs/recording.md says), no router (one line, exit 1), and the replay's own check of every
recorded payload; the recorder and Foxglove rows of the service table."""

from __future__ import annotations

import threading

import msgpack
import pytest
from mcap.writer import Writer
from test_recording import NS, odom, write_sample

from brooks import codec, mcapschema
from brooks.keys import Keys
from brooks.launch import record, replay
from brooks.launch.table import StackOptions, build_table
from brooks.launch.up import SERVICE_KINDS, select_services
from brooks.procs import free_port
from brooks.recording import RecordingWriter, open_recording


def nobody() -> list[str]:
    """Bus flags for a loopback port nothing listens on."""
    return ["--connect", f"tcp/127.0.0.1:{free_port()}"]


def exits(fn, argv) -> int:
    """``fn(argv)``'s exit status, whether it returns it or argparse raises it."""
    try:
        return fn(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(
    "argv",
    [
        [],  # no -o
        ["-o", "x.mcap", "--keys", ""],
        ["-o", "x.mcap", "--keys", "r0/odom,"],
        ["-o", "x.mcap", "--keys", "r0/**,r0/odom"],  # overlapping: a sample written twice
        ["-o", "x.mcap", "--keys", "r0/od#om"],
        ["-o", "x.mcap", "--progress", "-1"],
        ["-o", "/no/such/folder/x.mcap"],
        ["-o", "."],  # a folder
    ],
)
def test_record_bad_flags_exit_2(argv, capsys):
    assert exits(record.cli, argv + nobody()) == 2
    assert "brooks record" in capsys.readouterr().err


def test_record_and_replay_with_no_router_say_so_in_one_line(tmp_path, capsys):
    out = tmp_path / "x.mcap"
    assert record.cli(["-o", str(out), *nobody()]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no Brooks stack reachable" in err[0]
    assert not out.exists()  # nothing written without a stack
    write_sample(out)
    assert replay.cli([str(out), *nobody()]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no Zenoh router reachable" in err[0]


def test_replay_files_and_flags(tmp_path, capsys):
    good = tmp_path / "good.mcap"
    write_sample(good)
    for argv in (
        [str(tmp_path / "none.mcap")],  # missing: exit 2, like any bad argument
        [str(good), "--speed", "0"],
        [str(good), "--speed", "nan"],
        [str(good), "--speed", "2", "--lockstep"],
        [str(good), "--keys", ""],
        [str(good), "--lockstep", "--ack", "map/#"],
        [str(good), "--lockstep-timeout", "0"],
    ):
        assert exits(replay.cli, argv + nobody()) == 2, argv
        capsys.readouterr()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[:-40])
    foreign = tmp_path / "foreign.txt"
    foreign.write_text("not a recording\n")
    for path, what in ((cut, "damaged or truncated"), (foreign, "not an MCAP file")):
        assert replay.cli([str(path), *nobody()]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0], err


def test_replay_checks_every_payload_and_counts_what_it_drops(tmp_path):
    """A file another tool wrote under Brooks' profile: a payload that does not decode, and
    one of another class than its channel's, are dropped and counted; the rest go out."""
    path = tmp_path / "edited.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="brooks", library="a test")
        sid = w.register_schema("brooks.Odom", "jsonschema", mcapschema.schema_bytes(type(odom(0))))
        cid = w.register_channel(f"{NS}/r0/odom", "msgpack", sid, {"kind": "pub"})
        w.add_message(cid, 1, codec.encode(odom(0)), 0)
        w.add_message(cid, 2, b"\xc1garbage", 0)
        w.add_message(cid, 3, msgpack.packb({"type": "Odom", "robot": "r0"}), 0)  # fields missing
        clock = codec.registered()["Clock"](tick=1, t=0.1, mode="lockstep", speed=0.0, paused=False)
        w.add_message(cid, 4, codec.encode(clock), 0)  # a Clock on the Odom channel
        w.add_message(cid, 5, codec.encode(odom(1)), 0)
        w.add_metadata("brooks", {"namespace": NS})
        w.finish()
    rec = open_recording(path)
    player = replay.Replayer(None, Keys("live"), rec, ["live/**"], [], threading.Event())
    got = [msg for _m, msg in player.messages()]
    assert [m.tick for m in got] == [0, 1]
    assert sum(player.dropped.values()) == 3
    assert player.dropped["not its channel's message class"] == 1


def test_replay_cuts_ticks_at_the_simulators_messages(tmp_path):
    rec = open_recording(write_sample(tmp_path / "r.mcap").path)
    stamps = [replay.tick_of(msg) for _m, msg in replay.Replayer(
        None, Keys(NS), rec, [f"{NS}/**"], [], threading.Event()
    ).messages()]  # fmt: skip
    assert stamps == [(7, 0, "r0"), (7, 0, "r0"), None, (7, 1, "r0"), (7, 1, "r0"), None] + [
        (7, 2, "r0"),
        (7, 2, "r0"),
        None,
    ]
    assert replay.recorded_robots(rec) == ["r0"]


def test_a_lockstep_replay_leaves_the_consumers_keys_to_it():
    assert replay.consumer_keys("ns", "map/pose") == "ns/*/map/**"
    assert replay.consumer_keys("ns", "done") == "ns/*/done"
    skip = [replay.consumer_keys("ns", "map/pose")]
    assert not replay.chosen("r0/map/points", "ns", ["ns/**"], skip)
    assert replay.chosen("r0/odom", "ns", ["ns/**"], skip)
    assert not replay.chosen("r0/odom", "ns", ["ns/r1/**"], [])


def test_unclobbered_names_a_new_file_beside_the_first(tmp_path):
    first = tmp_path / "run.mcap"
    assert record.unclobbered(first) == first
    first.write_bytes(b"")
    (tmp_path / "run-1.mcap").write_bytes(b"")
    assert record.unclobbered(first) == tmp_path / "run-2.mcap"


def test_recorder_and_foxglove_rows(tmp_path):
    table = build_table(StackOptions(record=str(tmp_path / "r.mcap"), foxglove=8765))
    rows = {s.name: s for s in table}
    assert rows["recorder"].args == ("record", "-o", str(tmp_path / "r.mcap"), "--no-clobber")
    assert rows["foxglove"].args == ("foxglove", "--port", "8765")
    assert table[-1].kind == "recorder"
    assert "recorder" in SERVICE_KINDS and "foxglove" in SERVICE_KINDS
    assert [s.name for s in select_services(table, ("recorder",))] == ["recorder"]
    assert not any(s.kind in ("recorder", "foxglove") for s in build_table(StackOptions()))


def test_writer_refuses_a_file_it_cannot_create(tmp_path):
    with pytest.raises(OSError):
        RecordingWriter(tmp_path / "no" / "such" / "x.mcap", NS)
