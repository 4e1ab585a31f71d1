"""The durable map file: round trip, a torn last record ignored and cut off, a corrupt or foreign
file set aside with its good prefix kept, a store that cannot be opened switched off (never a
crash), and the mapper's reload (points back, lines rebuilt, batch numbers continued)."""

import logging

from brooks.services.mapper.core import Mapper, MapperOptions
from brooks.services.mapper.store import HEADER, MAGIC, MapStore, record

from brooks.messages import MapPoints
from tests.unit.test_mapper_core import info


def batch(seq, robot="r0"):
    """Five points on the wall y = 3, x from 0.1 * (5 seq) on."""
    xy = [v for i in range(5) for v in (0.1 * (5 * seq + i), 3.0)]
    return MapPoints(robot, 2 * seq, 0.2 * seq, seq, xy, 7)


def fill(path, n):
    store = MapStore(path, "r0")
    assert store.open().batches == []
    for k in range(n):
        assert store.append(batch(k))
    store.close()


def test_round_trip_creates_the_directory(tmp_path):
    path = tmp_path / "logs" / "deep" / "mapper.r0.map"
    fill(path, 3)
    assert path.read_bytes().startswith(MAGIC)
    found = MapStore(path, "r0").open()
    assert found.batches == [batch(0), batch(1), batch(2)]
    assert found.torn == 0 and found.bad is None


def test_a_torn_last_record_is_ignored_cut_off_and_reported(tmp_path, caplog):
    path = tmp_path / "m.map"
    fill(path, 3)
    whole = path.stat().st_size
    with open(path, "ab") as f:
        f.write(record(batch(3))[:-7])  # SIGKILL in the middle of a write
    store = MapStore(path, "r0")
    with caplog.at_level(logging.WARNING, "brooks.mapper"):
        found = store.open()
    assert len(found.batches) == 3 and found.torn > 0 and found.bad is None
    assert str(path) in caplog.text and "torn" in caplog.text
    assert path.stat().st_size == whole  # cut off, so the next record frames correctly
    store.append(batch(4))
    store.close()
    assert [b.seq for b in MapStore(path, "r0").open().batches] == [0, 1, 2, 4]


def test_a_last_record_with_a_bad_checksum_is_torn_too(tmp_path):
    path = tmp_path / "m.map"
    fill(path, 2)
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    found = MapStore(path, "r0").open()
    assert len(found.batches) == 1 and found.torn > 0 and found.bad is None


def test_corruption_before_the_end_sets_the_file_aside_and_keeps_the_good_prefix(tmp_path, caplog):
    path = tmp_path / "m.map"
    fill(path, 4)
    data = bytearray(path.read_bytes())
    second = len(MAGIC) + len(record(batch(0)))
    data[second + HEADER.size + 3] ^= 0xFF  # inside the second record's payload
    path.write_bytes(bytes(data))
    with caplog.at_level(logging.ERROR, "brooks.mapper"):
        found = MapStore(path, "r0").open()
    assert found.bad == f"record at byte {second}: checksum mismatch"
    assert found.batches == [batch(0)]
    assert found.renamed is not None and found.renamed.read_bytes() == bytes(data)
    assert str(path) in caplog.text and "checksum mismatch" in caplog.text
    assert MapStore(path, "r0").open().batches == [batch(0)]  # the fresh file holds it


def test_a_file_that_is_no_store_or_another_robots_is_set_aside(tmp_path):
    path = tmp_path / "m.map"
    path.write_bytes(b"LINES\n" + b"x" * 1000)
    found = MapStore(path, "r0").open()
    assert found.bad == "not a Brooks map store (wrong magic)" and found.batches == []
    assert found.renamed.name.startswith("m.map.bad-") and path.read_bytes() == MAGIC
    other = tmp_path / "o.map"
    store = MapStore(other, "r1")
    store.open()
    store.append(batch(0, robot="r1"))
    store.close()
    found = MapStore(other, "r0").open()
    assert "robot 'r1'" in found.bad and found.batches == []


def test_a_store_that_cannot_be_opened_is_off_not_fatal(tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the directory should be")
    store = MapStore(blocker / "m.map", "r0")
    with caplog.at_level(logging.ERROR, "brooks.mapper"):
        found = store.open()
    assert found.bad and found.batches == []
    assert store.append(batch(0)) is False  # mapping goes on without it
    assert str(blocker / "m.map") in caplog.text and "is off" in caplog.text


def test_killed_while_writing_the_magic(tmp_path):
    path = tmp_path / "m.map"
    path.write_bytes(MAGIC[:5])
    store = MapStore(path, "r0")
    assert store.open().bad is None
    store.append(batch(0))
    store.close()
    assert MapStore(path, "r0").open().batches == [batch(0)]


def test_the_mapper_reloads_points_rebuilds_lines_and_continues_the_numbers():
    batches = [batch(k) for k in range(10)]  # 50 points on y = 3 from x = 0 to 4.9
    mp = Mapper(info(), MapperOptions())
    assert mp.preload(batches) == 50
    snap = mp.snapshot()
    assert snap.xy == [v for b in batches for v in b.xy] and snap.seq == 9
    assert len(snap.lines) == 4 and abs(snap.lines[1] - 3.0) < 1e-6  # the wall, refitted
    assert mp.lines_due() is not None  # the rebuilt lines go out
