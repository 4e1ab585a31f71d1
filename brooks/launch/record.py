"""``brooks record [--keys PATTERN] -o FILE.mcap``: join a running stack, write what it says.

Every sample on the chosen keys (default every key of the namespace) goes into an MCAP file as
its exact wire bytes, one channel per key (brooks/recording.py; the schema of each channel is
its message class as a JSON Schema, brooks/mcapschema.py). The simulator's queryables
(``world``, each robot's ``info``) are asked once and their replies recorded too, so that
``brooks replay`` can serve them to a fresh mapper or dashboard; on stopping, every mapper's
``map/snapshot`` is asked and recorded, so the file ends with the maps as they stood. A
payload that no Brooks receiver would accept is counted and dropped, never written (the counts
are in the file's metadata and the last line). A progress line goes to stderr every few
seconds; SIGTERM or SIGINT (``brooks down`` stops a ``brooks up --record`` row so) closes the
file cleanly.

It logs in as the viewer (read-only): subscribing to the namespace and asking the read-only
queryables is everything it needs. No stack reachable: one line, exit 1; a bad flag or an
unwritable file: exit 2.
"""

from __future__ import annotations

import logging
import os
import queue
import sys
import threading
import time
from pathlib import Path

import zenoh

from brooks import bus, node
from brooks.logs import clip
from brooks.messages import MapSnapshot, RobotInfo, WorldInfo
from brooks.recording import REPLY, RecordingWriter, reason

log = logging.getLogger("brooks.record")

CONNECT_TIMEOUT_S = 2.0
"""s to reach the router before saying that no stack is running."""
PROGRESS_S = 5.0
"""Default s between two progress lines (``--progress``)."""
TOKEN = "recorder"
"""The process token ``<ns>/alive/recorder`` (held once the subscriptions are up)."""


def parse_keys(text: str, namespace: str) -> list[str]:
    """``--keys`` (comma-separated Zenoh key expressions under the namespace, e.g.
    ``r0/odom,r0/sonar`` or ``*/map/**``) -> full key expressions; ValueError for an empty, an
    invalid or two overlapping patterns (a sample would be written twice)."""
    parts = [p.strip() for p in text.split(",")]
    if not parts or any(not p for p in parts):
        raise ValueError(f"--keys {clip(text, 80)!r}: an empty pattern")
    exprs = []
    for part in parts:
        try:
            exprs.append(zenoh.KeyExpr(f"{namespace}/{part}"))
        except zenoh.ZError as exc:
            why = clip(str(exc).split(" at ")[0], 120)
            raise ValueError(f"--keys: {part!r} is not a key expression ({why})") from None
    for i, a in enumerate(exprs):
        for b in exprs[i + 1 :]:
            if a.intersects(b):
                raise ValueError(f"--keys: {a} and {b} overlap; give patterns that do not")
    return [str(e) for e in exprs]


def covers(patterns: list[str], key: str) -> bool:
    """Does one of the key expressions ``patterns`` include ``key``?"""
    k = zenoh.KeyExpr(key)
    return any(zenoh.KeyExpr(p).includes(k) for p in patterns)


class Capture:
    """Zenoh's samples in arrival order: the callback only stamps and queues (no decoding on
    Zenoh's thread); the recording thread writes them (``drain``)."""

    def __init__(self):
        self.queue: queue.SimpleQueue = queue.SimpleQueue()

    def __call__(self, sample: zenoh.Sample) -> None:
        self.queue.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def drain(self, writer: RecordingWriter, timeout: float) -> int:
        """Write everything queued (waiting up to ``timeout`` s for the first); how many."""
        n = 0
        try:
            item = self.queue.get(timeout=timeout)
            while True:
                writer.add(*item)
                n += 1
                item = self.queue.get_nowait()
        except queue.Empty:
            return n


class Replies:
    """The simulator's queryables, asked until they answer once: ``WorldInfo``, then the
    ``RobotInfo`` of every robot it lists; each reply recorded (kind ``reply``)."""

    def __init__(self, session, keys, patterns: list[str]):
        self.session, self.keys, self.patterns = session, keys, patterns
        self.world: WorldInfo | None = None
        self.pending: list[str] = []
        self.next_try = 0.0

    def poll(self, writer: RecordingWriter) -> None:
        """Ask what is still missing, at most once a second."""
        now = time.monotonic()
        if now < self.next_try or (self.world is not None and not self.pending):
            return
        self.next_try = now + 1.0
        if self.world is None:
            self.world = self._ask(writer, self.keys.world(), WorldInfo)
            if self.world is not None:
                self.pending = [self.keys.robot_info(r) for r in self.world.robots]
        for key in list(self.pending):
            if self._ask(writer, key, RobotInfo) is not None:
                self.pending.remove(key)

    def final_maps(self, writer: RecordingWriter, timeout: float = 3.0) -> int:
        """Ask every mapper for its map (``*/map/snapshot``) and record each reply: the
        recording ends with the maps as they stood; how many were recorded."""
        key = self.keys.map_snapshot("*")
        if not any(zenoh.KeyExpr(p).intersects(zenoh.KeyExpr(key)) for p in self.patterns):
            return 0
        n = 0
        try:
            replies = list(self.session.get(key, timeout=timeout))
        except Exception as exc:  # zenoh errors while the router is away
            log.debug("get %s failed: %s", key, exc)
            return 0
        for reply in replies:  # each on its robot's key (a reply carries the query's key)
            if reply.ok is None:
                continue
            data = reply.ok.payload.to_bytes()
            try:
                where = self.keys.map_snapshot(bus.decode(data, MapSnapshot).robot)
            except bus.DecodeError as exc:
                writer.dropped[reason(exc)] += 1
                continue
            if covers(self.patterns, where):
                n += writer.add(where, data, time.time_ns(), kind=REPLY)
        return n

    def _ask(self, writer: RecordingWriter, key: str, cls: type):
        """One query; the decoded reply (recorded when ``--keys`` covers its key) or None."""
        try:
            replies = list(self.session.get(key, timeout=1.0))
        except Exception as exc:  # zenoh errors while the router is away
            log.debug("get %s failed: %s", key, exc)
            return None
        for reply in replies:
            if reply.ok is None:
                continue
            data = reply.ok.payload.to_bytes()
            try:
                msg = bus.decode(data, cls)
            except bus.DecodeError as exc:
                log.warning("bad reply on %s: %s", key, clip(exc))
                continue
            if covers(self.patterns, key):
                writer.add(key, data, time.time_ns(), kind=REPLY)
            return msg
        return None


def main(
    cfg: bus.BusConfig,
    out: Path,
    patterns: list[str],
    progress_s: float,
    stop: threading.Event,
    fallback: bool = False,
) -> int:
    """Record until ``stop`` is set; 0 once the file is closed cleanly."""
    try:
        session = bus.open_operator(cfg, fallback)
    except bus.CredentialsError as exc:
        print(f"brooks record: {exc}", file=sys.stderr, flush=True)
        return 1
    if session is None:
        where = ", ".join(cfg.connect) or "(no endpoint)"
        print(
            f"brooks record: no Brooks stack reachable at {where} (is `brooks up` running? "
            f"if it used --port N, add --connect tcp/127.0.0.1:N)",
            file=sys.stderr,
            flush=True,
        )
        return 1
    keys = cfg.keys
    writer = RecordingWriter(out, cfg.namespace, ",".join(patterns))
    capture = Capture()
    code = 0
    with session:
        subs = [session.declare_subscriber(p, capture) for p in patterns]
        replies = Replies(session, keys, patterns)
        next_line = time.monotonic() + progress_s
        try:
            with node.tokens(session, keys.alive(TOKEN)):
                log.info("recording %s to %s", ", ".join(patterns), out)
                while not stop.is_set():
                    capture.drain(writer, 0.1)
                    replies.poll(writer)
                    if progress_s and time.monotonic() >= next_line:
                        next_line = time.monotonic() + progress_s
                        print(f"brooks record: {writer.progress()}", file=sys.stderr, flush=True)
                for sub in subs:
                    sub.undeclare()
                capture.drain(writer, 0.0)  # what arrived before the undeclaration
                replies.final_maps(writer)
        except OSError as exc:  # the disk filled up, the file went away
            print(f"brooks record: writing {out} failed: {exc}", file=sys.stderr, flush=True)
            code = 1
        finally:
            try:
                writer.finish()
            except OSError as exc:
                print(f"brooks record: closing {out} failed: {exc}", file=sys.stderr, flush=True)
                code = 1
    if code == 0:
        dropped = ", ".join(f"{k} {v}" for k, v in sorted(writer.dropped.items()))
        print(
            f"brooks record: wrote {out}: {writer.progress()}"
            + (f" ({dropped})" if dropped else "")
            + f"; {time.process_time():.2f} s CPU",  # this process, start-up included
            file=sys.stderr,
            flush=True,
        )
    return code


def check_output(path: str) -> Path:
    """``-o``: a file that can be written (its folder exists and is writable, and it is not a
    folder or a read-only file); ValueError with the reason otherwise. Never creates it."""
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ValueError(f"-o {path}: is a folder")
    if not folder.is_dir():
        raise ValueError(f"-o {path}: no folder {folder}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"-o {path}: not writable")
    if not p.exists() and not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"-o {path}: folder {folder} is not writable")
    return p.resolve()


def unclobbered(path: Path) -> Path:
    """``path`` if nothing is there yet, else the first free ``STEM-N.SUFFIX`` beside it (a
    supervised recorder that is restarted keeps what its first run wrote)."""
    n = 0
    candidate = path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return candidate


def cli(argv: list[str]) -> int:
    """``brooks record``: flags checked (exit 2 on a bad one), then record until stopped."""
    parser = node.parser("brooks record", __doc__.split("\n\n")[0], "viewer")
    parser.add_argument("-o", "--output", required=True, metavar="FILE.mcap", help="the file")
    parser.add_argument(
        "--keys",
        default="**",
        metavar="PATTERN",
        help="comma-separated key expressions under the namespace (default **: every key), "
        "e.g. 'r0/odom,r0/sonar' or '*/map/**'",
    )
    parser.add_argument(
        "--progress",
        type=node.number(float, 0.0),
        default=PROGRESS_S,
        metavar="S",
        help=f"seconds between progress lines on stderr (default {PROGRESS_S:g}; 0: none)",
    )
    parser.add_argument(
        "--no-clobber",
        action="store_true",
        help="if FILE exists, write FILE-1.mcap (-2, ...) beside it instead of replacing it",
    )
    args = parser.parse_args(argv)
    cfg = bus.bus_from_args(args, parser)
    try:
        patterns = parse_keys(args.keys, cfg.namespace)
        out = check_output(args.output)
    except ValueError as exc:
        parser.error(str(exc))
    if args.no_clobber:
        out = unclobbered(out)
    cfg.connect_timeout = CONNECT_TIMEOUT_S
    fallback = bus.default_credentials(cfg, "viewer")
    return node.run(args, main, cfg, out, patterns, args.progress, fallback=fallback)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
