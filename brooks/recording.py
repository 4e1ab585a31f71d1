"""A Brooks recording: an MCAP file of wire payloads, one channel per key (and message class).

``RecordingWriter`` takes ``(key, payload, receive time)`` and writes the payload's exact bytes
to the channel of its key, once the codec has accepted it (``brooks.codec.decode``, the check
every Brooks receiver makes): a payload no receiver would take is counted in ``dropped`` by
reason and never written, so every message of a recording fits its channel's schema. Times:
``log_time`` is the receive time (ns since the epoch, made strictly increasing, so the file
order is the arrival order); ``publish_time`` is the message's sim time (``t``, or ``tick *
dt``), ns, else its receive time. Replies of the simulator's queryables (``WorldInfo``,
``RobotInfo``) are recorded on the query's key with channel metadata ``kind=reply``.

``open_recording`` reads one back (``RecordingError`` with the reason for a missing, truncated
or foreign file); ``Recorded`` is one message with its key relative to the recorded namespace.
Nothing here touches the bus.
"""

from __future__ import annotations

import json
import re
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from brooks import mcapschema, messages  # noqa: F401 - messages registers every class
from brooks.codec import DecodeError, decode

PROFILE = "brooks"
"""The MCAP header's profile of a Brooks recording."""
METADATA = "brooks"
"""Name of the recording's metadata record: namespace, keys, counts (``RecordingWriter.finish``)."""
PUB, REPLY = "pub", "reply"
"""Channel kinds (channel metadata ``kind``): a published sample, a queryable's reply."""


MAGIC = b"\x89MCAP0\r\n"
"""The first (and last) bytes of every MCAP file."""


def why(exc: Exception) -> str:
    """A parser's complaint in a few words (its class name when it says nothing)."""
    return str(exc)[:120] or type(exc).__name__


class RecordingError(Exception):
    """A recording cannot be read: missing, not MCAP, truncated, or no Brooks channels."""


@dataclass
class Recorded:
    """One recorded message: ``key`` relative to the namespace (``r0/odom``), the exact wire
    ``payload``, its message class name, channel kind, and times in ns."""

    key: str
    payload: bytes
    type: str
    kind: str
    log_time: int
    publish_time: int


def relative(key: str, namespace: str) -> str | None:
    """``key`` without the ``namespace/`` prefix; None for a key outside the namespace."""
    prefix = namespace + "/"
    return key[len(prefix) :] if key.startswith(prefix) else None


def reason(exc: Exception) -> str:
    """A refusal's kind for the ``dropped`` counts: its text before the first colon, numbers
    as N (``payload of N bytes, limit N``), so counts do not split by value."""
    return re.sub(r"\d+", "N", str(exc).split(":")[0])[:60]


class RecordingWriter:
    """Writes a recording to ``path`` (created or truncated; OSError if it cannot be).

    Not thread-safe: one thread writes (``brooks record`` queues Zenoh's samples to it)."""

    def __init__(self, path: str | Path, namespace: str, keys: str = "**"):
        self.path = Path(path)
        self.namespace, self.keys = namespace, keys
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by finish()
        self._writer = Writer(self._file, compression=CompressionType.LZ4)
        self._writer.start(profile=PROFILE, library="brooks record")
        self._schemas: dict[type, int] = {}
        self._channels: dict[tuple[str, type, str], int] = {}
        self._seq: Counter = Counter()
        self._last_log = 0
        self.dt: float | None = None  # s, the control period, once a WorldInfo was seen
        self.messages = 0
        self.bytes = 0  # payload bytes written
        self.dropped: Counter = Counter()  # reason -> payloads not written
        self.started = time.time_ns()
        self.finished = False

    def _schema(self, cls: type) -> int:
        sid = self._schemas.get(cls)
        if sid is None:
            name, data = mcapschema.schema_name(cls), mcapschema.schema_bytes(cls)
            sid = self._writer.register_schema(name, mcapschema.SCHEMA_ENCODING, data)
            self._schemas[cls] = sid
        return sid

    def _channel(self, key: str, cls: type, kind: str) -> int:
        cid = self._channels.get((key, cls, kind))
        if cid is None:
            meta = {"namespace": self.namespace, "kind": kind}
            cid = self._writer.register_channel(
                key, mcapschema.MESSAGE_ENCODING, self._schema(cls), meta
            )
            self._channels[(key, cls, kind)] = cid
        return cid

    def add(self, key: str, payload: bytes, received_ns: int, kind: str = PUB) -> bool:
        """Write one payload received on ``key`` at ``received_ns`` (ns since the epoch); False
        (and counted in ``dropped``) when the codec refuses it or the key is outside the
        namespace."""
        if relative(key, self.namespace) is None:
            self.dropped["outside the namespace"] += 1
            return False
        try:
            msg = decode(payload)
        except DecodeError as exc:
            self.dropped[reason(exc)] += 1
            return False
        cls = type(msg)
        if cls.__name__ == "WorldInfo":
            self.dt = msg.dt
        log_time = max(received_ns, self._last_log + 1)  # strictly increasing: file order
        self._last_log = log_time
        sim = mcapschema.sim_time_ns(msg, self.dt)
        cid = self._channel(key, cls, kind)
        self._writer.add_message(
            cid, log_time, payload, log_time if sim is None else sim, self._seq[cid]
        )
        self._seq[cid] += 1
        self.messages += 1
        self.bytes += len(payload)
        return True

    def progress(self) -> str:
        """One line: messages, MB and channels so far, and what was dropped."""
        dropped = sum(self.dropped.values())
        return (
            f"{self.messages:,} messages, {self.bytes / 1e6:.1f} MB, "
            f"{len(self._channels)} channels, {dropped} dropped"
        )

    def finish(self, **extra: str) -> None:
        """Write the metadata and the summary and close the file (idempotent); ``extra``:
        more metadata entries (strings)."""
        if self.finished:
            return
        self.finished = True
        meta = {
            "namespace": self.namespace,
            "keys": self.keys,
            "messages": str(self.messages),
            "payload_bytes": str(self.bytes),
            "dropped": json.dumps(dict(self.dropped), sort_keys=True),
            "started_ns": str(self.started),
            "finished_ns": str(time.time_ns()),
            **extra,
        }
        try:
            self._writer.add_metadata(METADATA, meta)
            self._writer.finish()
        finally:
            self._file.close()


@dataclass
class Recording:
    """An opened recording: its namespace, channel topics and message count (from the
    summary), and ``messages()`` in file (arrival) order."""

    path: Path
    namespace: str
    topics: dict[str, str]  # key relative to the namespace -> message class name
    count: int
    metadata: dict[str, str]

    def messages(self, kinds: tuple[str, ...] = (PUB, REPLY)) -> Iterator[Recorded]:
        """Every Brooks message of ``kinds``, in the order it was recorded; RecordingError if
        the file turns out to be damaged part way."""
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                for schema, channel, message in reader.iter_messages(log_time_order=True):
                    if channel.message_encoding != mcapschema.MESSAGE_ENCODING or schema is None:
                        continue
                    kind = channel.metadata.get("kind", PUB)
                    key = relative(channel.topic, self.namespace)
                    if key is None or kind not in kinds:
                        continue
                    name = schema.name.removeprefix(mcapschema.SCHEMA_PREFIX)
                    yield Recorded(
                        key, message.data, name, kind, message.log_time, message.publish_time
                    )
        except Exception as exc:  # any parser error: McapError, struct.error, EOFError, ...
            raise RecordingError(f"{self.path}: damaged recording ({why(exc)})") from None


def open_recording(path: str | Path) -> Recording:
    """Open ``path``; RecordingError (one line: what is wrong) when it is missing, no MCAP
    file, has no summary (a recorder that was killed: its messages may be recovered with
    ``mcap recover``), or holds no Brooks channel."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            magic = f.read(len(MAGIC))
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({why(exc)})") from None
    if magic != MAGIC:
        raise RecordingError(f"{path}: not an MCAP file")
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            header = reader.get_header()
            summary = reader.get_summary()
            metadata = {}
            for record in reader.iter_metadata():
                if record.name == METADATA:
                    metadata = dict(record.metadata)
    except Exception as exc:  # any parser error: McapError, struct.error, EOFError, ...
        raise RecordingError(
            f"{path}: a damaged or truncated MCAP file ({why(exc)}; `mcap recover` may save "
            f"its messages)"
        ) from None
    if summary is None:
        raise RecordingError(f"{path}: no MCAP summary (the recorder did not close the file)")
    if header.profile != PROFILE or "namespace" not in metadata:
        raise RecordingError(f"{path}: an MCAP file, but not a Brooks recording")
    namespace = metadata["namespace"]
    topics = {}
    for channel in summary.channels.values():
        key = relative(channel.topic, namespace)
        schema = summary.schemas.get(channel.schema_id)
        if key is not None and schema is not None:
            topics[key] = schema.name.removeprefix(mcapschema.SCHEMA_PREFIX)
    count = summary.statistics.message_count if summary.statistics else 0
    return Recording(path, namespace, topics, count, metadata)
