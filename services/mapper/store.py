"""The durable map: an append-only file of the mapper's point batches, reloaded at start.

Format (``MAGIC`` then records, nothing else):

    MAGIC   b"BROOKS-MAP 1\\n" (13 bytes)
    record  length: uint32 big-endian | crc32 of the payload: uint32 big-endian | payload
    payload one ``MapPoints`` exactly as it goes on the bus (``brooks.codec.encode``, msgpack)

Each batch is one ``write`` of one record followed by ``flush``, before it is published: the
bytes are then in the kernel, so a SIGKILL of the mapper loses at most the batch being written
(a power cut may lose more; there is no fsync, which would cost a disk round trip per batch).

On load:
- a missing file (and its directory) is created;
- a torn last record (shorter than its header says, or a last record whose checksum fails) is
  ignored and cut off the file, and reported;
- anything else that does not read (a wrong magic, a bad length or checksum before the end, a
  record that does not decode as a ``MapPoints`` of this robot, an unreadable file) is reported
  with the path and the reason; the file is renamed to ``PATH.bad-<UTC time>`` and a fresh file
  is started with the good records before the fault, so the map keeps what can be trusted;
- if even that fails (the path is a directory, no permission), the store is off: the mapper maps
  on without it and says so once.
"""

from __future__ import annotations

import logging
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from brooks.codec import DecodeError, decode, encode, max_bytes
from brooks.logs import clip
from brooks.messages import MapPoints

log = logging.getLogger("brooks.mapper")

MAGIC = b"BROOKS-MAP 1\n"
HEADER = struct.Struct(">II")
MAX_FILE = 1 << 30
"""bytes: a larger store is not read (about 8 million batches; a day of mapping is far less)."""


@dataclass
class Loaded:
    """What ``MapStore.open`` found."""

    batches: list[MapPoints] = field(default_factory=list)
    torn: int = 0  # bytes of a torn last record that were cut off
    bad: str | None = None  # why the file was set aside, if it was
    renamed: Path | None = None  # where the bad file went


class MapStore:
    """``open()`` once (it returns what was stored), then ``append(batch)`` per batch."""

    def __init__(self, path: str | Path, robot: str):
        self.path, self.robot = Path(path), robot
        self.file = None
        self.written = 0  # batches appended by this process
        self.failures = 0  # appends that failed (disk full, ...)

    def open(self) -> Loaded:
        """Read the file, repair or set it aside as the module doc says, and open it to append."""
        found = Loaded()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            data = self._read()
        except OSError as exc:
            data, found.bad = b"", f"cannot read: {exc.strerror or exc}"
        good = len(MAGIC)
        if data is not None and found.bad is None:
            found.batches, good, found.bad, found.torn = self._parse(data)
        try:
            if found.bad is not None:
                found.renamed = self._set_aside(found)
                self._fresh(found.batches)
            elif data is None or good < len(MAGIC):
                self._fresh([])
            else:
                if found.torn:
                    log.warning(
                        "map store %s: ignored a torn last record (%d bytes) after %d batches",
                        self.path,
                        found.torn,
                        len(found.batches),
                    )
                self.file = open(self.path, "r+b")
                self.file.truncate(good)
                self.file.seek(good)
        except OSError as exc:
            log.error("map store %s is off: %s", self.path, clip(exc.strerror or exc))
            self.file = None
        return found

    def _read(self) -> bytes | None:
        """The file's bytes; None if there is no file (or an empty one)."""
        if not self.path.exists():
            return None
        size = self.path.stat().st_size
        if size > MAX_FILE:
            raise OSError(f"{size} bytes, more than the {MAX_FILE} a store may hold")
        data = self.path.read_bytes()
        return data or None

    def _parse(self, data: bytes):
        """(batches, end of the last good record, why it is bad or None, torn bytes)."""
        if not data.startswith(MAGIC):
            if MAGIC.startswith(data):  # killed while writing the magic itself
                return [], 0, None, len(data)
            return [], 0, "not a Brooks map store (wrong magic)", 0
        batches, pos, limit = [], len(MAGIC), max_bytes(MapPoints)
        while pos < len(data):
            if len(data) - pos < HEADER.size:
                return batches, pos, None, len(data) - pos
            size, crc = HEADER.unpack_from(data, pos)
            end = pos + HEADER.size + size
            if size > limit:
                return batches, pos, f"record at byte {pos}: length {size} > {limit}", 0
            if end > len(data):
                return batches, pos, None, len(data) - pos
            payload = data[pos + HEADER.size : end]
            if zlib.crc32(payload) != crc:
                if end == len(data):
                    return batches, pos, None, len(data) - pos
                return batches, pos, f"record at byte {pos}: checksum mismatch", 0
            try:
                batch = decode(payload, MapPoints)
            except DecodeError as exc:
                return batches, pos, f"record at byte {pos}: {clip(exc)}", 0
            if batch.robot != self.robot:
                why = f"record at byte {pos} is robot {clip(batch.robot, 64)!r}, not {self.robot!r}"
                return batches, pos, why, 0
            batches.append(batch)
            pos = end
        return batches, pos, None, 0

    def _set_aside(self, found: Loaded) -> Path | None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        target = self.path.with_name(f"{self.path.name}.bad-{stamp}")
        n = 1
        while target.exists():
            target = self.path.with_name(f"{self.path.name}.bad-{stamp}-{n}")
            n += 1
        moved = None
        if self.path.exists():
            self.path.rename(target)
            moved = target
        log.error(
            "map store %s: %s; %s, starting a fresh file with the %d good batches before it",
            self.path,
            found.bad,
            f"renamed it to {moved.name}" if moved else "nothing to rename",
            len(found.batches),
        )
        return moved

    def _fresh(self, batches: list[MapPoints]) -> None:
        self.file = open(self.path, "wb")
        self.file.write(MAGIC + b"".join(record(b) for b in batches))
        self.file.flush()

    def append(self, batch: MapPoints) -> bool:
        """Write one batch and flush it; False (logged, counted) when the store is off or fails."""
        if self.file is None:
            return False
        try:
            self.file.write(record(batch))
            self.file.flush()
        except OSError as exc:
            self.failures += 1
            if self.failures <= 10 or self.failures % 100 == 0:
                log.error("map store %s: append failed (#%d): %s", self.path, self.failures, exc)
            return False
        self.written += 1
        return True

    def close(self) -> None:
        """Close the file (every record is flushed already); appends after it are dropped."""
        if self.file is not None:
            try:
                self.file.close()
            except OSError:
                pass
            self.file = None


def record(batch: MapPoints) -> bytes:
    """One framed record for ``batch``."""
    payload = encode(batch)
    return HEADER.pack(len(payload), zlib.crc32(payload)) + payload
