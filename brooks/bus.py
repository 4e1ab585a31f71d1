"""The one Zenoh helper every service uses: config from CLI flags, sessions, typed pub/sub/query.

Services take a ``BusConfig`` (where the router is, which namespace); ``open_session`` turns it
into a session. ``Inbox`` decodes samples on Zenoh's thread into a queue and counts and logs
what it rejects, so a malformed message never reaches a service's logic.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import threading
from dataclasses import dataclass, field
from typing import Any

import zenoh

from brooks.codec import DecodeError, decode, encode, max_bytes
from brooks.keys import DEFAULT_NAMESPACE, Keys, check_namespace, is_chunk
from brooks.logs import clip

log = logging.getLogger("brooks.bus")

DEFAULT_PORT = 7447
RUNTIME = (
    "(rx: (handover: app), acc: (handover: app), net: (handover: app), "
    "app: (worker_threads: 1), tx: (worker_threads: 1))"
)
"""Zenoh's thread layout in every Brooks process (the ``ZENOH_RUNTIME`` variable, RON): the
receive, accept and network tasks run on the one application worker thread, transmission on
its own. Fewer threads means fewer wake-ups per message, which is what a tick costs on a small
machine (docs/benchmarks.md). A ``ZENOH_RUNTIME`` already in the environment wins."""

LEASE_MS = 2000
"""Transport lease: a hung (not dead) process loses its liveliness tokens within ~this."""


@dataclass
class BusConfig:
    """How a process joins the Zenoh network."""

    connect: list[str] = field(default_factory=lambda: [f"tcp/127.0.0.1:{DEFAULT_PORT}"])
    listen: list[str] = field(default_factory=list)
    mode: str = "client"
    namespace: str = DEFAULT_NAMESPACE
    multicast: bool = False
    overrides: dict[str, str] = field(default_factory=dict)  # raw KEY -> JSON5 value
    connect_timeout: float | None = None  # s to reach a router; None: keep trying for ever

    @property
    def keys(self) -> Keys:
        return Keys(self.namespace)

    def to_args(self) -> list[str]:
        """The CLI flags that recreate this config in a child process."""
        args = ["--zenoh-mode", self.mode, "--namespace", self.namespace]
        for e in self.connect:
            args += ["--connect", e]
        for e in self.listen:
            args += ["--listen", e]
        if self.multicast:
            args.append("--multicast")
        for k, v in self.overrides.items():
            args += ["--cfg", f"{k}:{v}"]
        return args


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    """Add the shared Zenoh flags (as in zenoh-python's examples)."""
    g = parser.add_argument_group("zenoh")
    g.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"router endpoint (default tcp/127.0.0.1:{DEFAULT_PORT})",
    )
    g.add_argument("--listen", action="append", default=None, metavar="ENDPOINT")
    g.add_argument(
        "--zenoh-mode",
        choices=["client", "peer", "router"],
        default="client",
        help="Zenoh session mode (default client)",
    )
    g.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="key prefix (default brooks)")
    g.add_argument("--multicast", action="store_true", help="enable multicast scouting")
    g.add_argument(
        "--cfg", action="append", default=[], metavar="KEY:JSON5", help="raw Zenoh config override"
    )


def bus_from_args(args: argparse.Namespace, parser: argparse.ArgumentParser) -> BusConfig:
    """Build a BusConfig from parsed flags; bad values exit 2 through ``parser.error``."""
    overrides = {}
    for item in args.cfg:
        key, sep, value = item.partition(":")
        if not sep or not key:
            parser.error(f"--cfg {item!r}: expected KEY:JSON5")
        overrides[key] = value
    try:
        check_namespace(args.namespace)
    except ValueError as exc:
        parser.error(str(exc))
    connect = args.connect
    if connect is None:
        connect = [] if args.zenoh_mode == "router" else [f"tcp/127.0.0.1:{DEFAULT_PORT}"]
    return BusConfig(
        connect=connect,
        listen=args.listen or [],
        mode=args.zenoh_mode,
        namespace=args.namespace,
        multicast=args.multicast,
        overrides=overrides,
    )


MAX_MESSAGE = (8 << 20) + (64 << 10)
"""bytes: the largest Zenoh message any Brooks process takes in (``transport/link/rx/
max_message_size``; Zenoh's default is 1 GiB). A larger one is dropped by the first Brooks
process that reassembles it, the router included, so it never reaches the services. 8 MiB of
payload plus 64 KiB for key and headers: the largest Brooks payload (``MAX_BYTES`` of MapPoints
and MapLines) fits; a single 16 MiB message already stalls a Brooks router for 5 s
(docs/protocol.md "Zenoh limits", ``bench/bench_sessions.py``)."""

LIMITS = {
    "transport/shared_memory/enabled": "false",
    "transport/link/rx/max_message_size": str(MAX_MESSAGE),
}
"""Zenoh settings every Brooks process gets (``--cfg`` overrides still win). Shared memory off:
Zenoh maps every sending process's 16 MiB SHM pool into each receiver and never unmaps it
(about 19 MB of RSS per sending process, for ever), and an SHM message is not fragmented, so
``max_message_size`` would not bound it. Brooks runs on loopback TCP; SHM is negotiated, so a
receiver with it off makes every sender fall back to TCP."""


def zenoh_config(bus: BusConfig) -> zenoh.Config:
    """Translate a BusConfig into a zenoh.Config (JSON5 values, see zenoh-viser-notes).

    Every process, router or not, gets the ``LIMITS`` (bounds on what the bus takes in).
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(bus.mode))
    if bus.connect:
        conf.insert_json5("connect/endpoints", json.dumps(bus.connect))
        if bus.mode == "router":
            timeout_ms = 0
        elif bus.connect_timeout is None:
            timeout_ms = -1
        else:
            timeout_ms = max(1, int(bus.connect_timeout * 1000))
        conf.insert_json5("connect/timeout_ms", str(timeout_ms))
    if bus.listen:
        conf.insert_json5("listen/endpoints", json.dumps(bus.listen))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bus.multicast))
    conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    for key, value in LIMITS.items():
        conf.insert_json5(key, value)
    for key, value in bus.overrides.items():
        conf.insert_json5(key, value)
    return conf


def router_bus(port: int, namespace: str = DEFAULT_NAMESPACE) -> BusConfig:
    """Config of an embedded router listening on 127.0.0.1:port."""
    return BusConfig(
        connect=[], listen=[f"tcp/127.0.0.1:{port}"], mode="router", namespace=namespace
    )


def client_bus(port: int, namespace: str = DEFAULT_NAMESPACE) -> BusConfig:
    """Config of a client of the router at 127.0.0.1:port."""
    return BusConfig(connect=[f"tcp/127.0.0.1:{port}"], namespace=namespace)


def peer_bus(port: int, namespace: str = DEFAULT_NAMESPACE) -> BusConfig:
    """Config of a peer that joins through the router at 127.0.0.1:port.

    It listens on a free loopback port, which the router gossips to the other peers, so data
    goes process to process (one hop, not two via the router); the router stays for discovery,
    queryables and liveliness. Multicast stays off.
    """
    return BusConfig(
        connect=[f"tcp/127.0.0.1:{port}"],
        listen=["tcp/127.0.0.1:0"],
        mode="peer",
        namespace=namespace,
    )


def open_session(bus: BusConfig) -> zenoh.Session:
    """Open a session; use it as ``with open_session(bus) as session:``.

    Zenoh reads its thread layout once, when a process opens its first session: a router keeps
    Zenoh's own layout (on Brooks' one-thread layout a router forwarding a large message froze
    every link for 5 s: docs/protocol.md, "Zenoh limits"), so a process that embeds a router
    opens it first; every other process gets ``RUNTIME``."""
    if bus.mode != "router":
        os.environ.setdefault("ZENOH_RUNTIME", RUNTIME)
    return zenoh.open(zenoh_config(bus))


def publisher(session: zenoh.Session, key: str):
    """A reliable publisher that blocks rather than silently drops under load."""
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE,
    )


def put(pub, msg: Any) -> None:
    """Encode and publish one message."""
    pub.put(encode(msg))


class Inbox:
    """A subscriber handler: decode each sample, queue ``(key, message)``, count rejects.

    Runs on Zenoh's thread and never blocks; the service reads ``inbox.queue``. With
    ``on_message`` each accepted ``(key, message)`` goes to ``on_message(key, msg)`` on Zenoh's
    thread instead of the queue: one thread wake-up less per message, for a handler that is short
    and does its own locking (callbacks may run on several threads at once).
    """

    def __init__(
        self,
        expected: type | tuple[type, ...] | None = None,
        name: str = "inbox",
        on_message=None,
        limit: int | None = None,
    ):
        self.expected = expected if isinstance(expected, tuple) or expected is None else (expected,)
        self.limit = limit or max(max_bytes(c) for c in self.expected or (object,))
        """bytes: a larger payload is rejected unread (the expected classes' ``MAX_BYTES``)."""
        self.name = name
        self.on_message = on_message
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.accepted = 0
        self.rejected = 0
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            size = len(sample.payload)
            if size > self.limit:
                raise DecodeError(f"payload of {size} bytes, limit {self.limit}")
            msg = decode(sample.payload.to_bytes())
            if self.expected is not None and not isinstance(msg, self.expected):
                raise DecodeError(f"unexpected message type {type(msg).__name__}")
        except DecodeError as exc:
            self.reject(key, exc)
            return
        with self._lock:
            self.accepted += 1
        if self.on_message is None:
            self.queue.put((key, msg))
            return
        try:
            self.on_message(key, msg)
        except Exception:  # a handler bug must not kill Zenoh's thread
            log.exception("%s: handler failed on %s", self.name, key)

    def reject(self, key: str, reason: object) -> None:
        """Count and log (the first ten, then every hundredth) one dropped message."""
        with self._lock:
            self.rejected += 1
            n = self.rejected
        if n <= 10 or n % 100 == 0:
            log.warning("%s: rejected message #%d on %s: %s", self.name, n, clip(key), clip(reason))

    def get(self, timeout: float | None = None):
        """Next ``(key, message)`` or None after ``timeout`` seconds."""
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self) -> list:
        """Everything queued now."""
        out = []
        while True:
            try:
                out.append(self.queue.get_nowait())
            except queue.Empty:
                return out


def request(
    session: zenoh.Session,
    key: str,
    msg: Any = None,
    expected: type | None = None,
    timeout: float = 5.0,
) -> list:
    """Send a request (``msg`` None: no payload) to a queryable; return the decoded replies.

    Replies that do not decode are logged and dropped.
    """
    out = []
    payload = encode(msg) if msg is not None else None
    for reply in session.get(key, payload=payload, timeout=timeout):
        if reply.ok is None:
            continue
        try:
            out.append(decode(reply.ok.payload.to_bytes(), expected))
        except DecodeError as exc:
            log.warning("bad reply on %s: %s", key, exc)
    return out


def fetch(session: zenoh.Session, key: str, expected: type, timeout: float = 2.0):
    """The first reply on ``key`` that decodes as ``expected`` (no payload sent), or None.

    Never raises: a Zenoh error while the router is away is logged at debug level.
    """
    try:
        for reply in session.get(key, timeout=timeout):
            if reply.ok is None:
                continue
            try:
                return decode(reply.ok.payload.to_bytes(), expected)
            except DecodeError as exc:
                log.warning("bad reply on %s: %s", key, exc)
    except Exception as exc:  # zenoh errors while the router is away
        log.debug("get %s failed: %s", key, exc)
    return None


def fetch_until(
    session: zenoh.Session, key: str, expected: type, stop: threading.Event, retry_s: float = 0.5
):
    """Ask ``key`` until it answers (services start in any order); None if ``stop`` is set."""
    while not stop.is_set():
        value = fetch(session, key, expected)
        if value is not None:
            return value
        stop.wait(retry_s)
    return None


def join_robot(session: zenoh.Session, keys: Keys, robot: str, handler, stop: threading.Event):
    """Subscribe ``handler`` to ``robot``'s odom and sonar, then fetch its ``RobotInfo``
    (retrying until the simulator answers). Returns (subscribers, info); info is None if
    ``stop`` was set first. The way every service that reads a robot's sensors starts."""
    from brooks.messages import RobotInfo  # local: messages import codec only

    subs = [
        session.declare_subscriber(keys.odom(robot), handler),
        session.declare_subscriber(keys.sonar(robot), handler),
    ]
    return subs, fetch_until(session, keys.robot_info(robot), RobotInfo, stop)


def serve(
    session: zenoh.Session, key: str, handler, expected: type | None = None, name: str = "queryable"
):
    """Declare a queryable whose ``handler(request) -> reply message`` runs on Zenoh's thread.

    A request that does not decode gets a ``Reply(ok=False)`` and is counted.
    """
    from brooks.messages import Reply  # local: messages import codec only

    stats = {"rejected": 0}

    def on_query(query: zenoh.Query) -> None:
        try:
            req = read_request(query, expected)
        except DecodeError as exc:
            stats["rejected"] += 1
            log.warning("%s: rejected request: %s", name, clip(exc))
            answer(query, Reply(ok=False, message=f"bad request: {clip(exc)}"))
            return
        try:
            result = handler(req)
        except Exception as exc:  # a handler bug must not kill the service
            log.exception("%s: handler failed", name)
            result = Reply(ok=False, message=f"error: {clip(exc)}")
        answer(query, result)

    return Served(session.declare_queryable(key, on_query), stats)


MAX_REQUEST = 4096
"""bytes: the largest request payload any queryable reads (every request is a few fields)."""


def read_request(query: zenoh.Query, expected: type | None):
    """A query's payload, decoded as ``expected`` (raw bytes when None); DecodeError if it is
    oversized or malformed. No payload reads as empty."""
    payload = query.payload
    if payload is not None and len(payload) > MAX_REQUEST:
        raise DecodeError(f"request of {len(payload)} bytes, limit {MAX_REQUEST}")
    data = payload.to_bytes() if payload is not None else b""
    return decode(data, expected) if expected is not None else data


def answer(query: zenoh.Query, reply: Any) -> None:
    """Reply to ``query``; never raises. A reply that breaks a codec limit becomes a short
    error reply; a requester that went away is only logged."""
    from brooks.messages import Reply  # local: messages import codec only

    try:
        try:
            data = encode(reply)
        except Exception as exc:
            log.exception("reply on %s could not be encoded", clip(query.key_expr))
            data = encode(Reply(ok=False, message=f"error: reply not encodable: {clip(exc)}"))
        query.reply(query.key_expr, data)
    except Exception as exc:  # zenoh errors
        log.warning("could not answer %s: %s", clip(query.key_expr), clip(exc))


class Served:
    """A declared queryable plus its ``stats`` (zenoh's Queryable takes no new attributes)."""

    def __init__(self, queryable, stats: dict):
        self.queryable, self.stats = queryable, stats

    def undeclare(self) -> None:
        self.queryable.undeclare()

    def __getattr__(self, name):
        return getattr(self.queryable, name)


def alive_names(session: zenoh.Session, key: str, timeout: float = 1.0) -> set[str]:
    """The last chunk of every liveliness token matching ``key`` now."""
    names = set()
    for reply in session.liveliness().get(key, timeout=timeout):
        if reply.ok is not None:
            names.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return names


MAX_TOKENS = 64
"""Live names a ``Liveliness`` tracks under one key expression; more are ignored and counted."""


class Liveliness:
    """Tracks the tokens under a key expression; ``names`` is the live set, kept current.

    Bounded: names that are no valid key chunk (``brooks.keys.check_chunk``, at most 64
    characters) and names beyond ``MAX_TOKENS`` are ignored and counted in ``ignored``."""

    def __init__(self, session: zenoh.Session, key: str, limit: int = MAX_TOKENS):
        self._lock = threading.Lock()
        self._names: set[str] = set()
        self.limit = limit
        self.ignored = 0
        self.changed = threading.Event()
        self._sub = session.liveliness().declare_subscriber(key, self._on, history=True)

    def _on(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind != zenoh.SampleKind.PUT:
                self._names.discard(name)
            elif is_chunk(name) and len(self._names) < self.limit:
                self._names.add(name)
            else:
                self.ignored += 1
                if self.ignored <= 10 or self.ignored % 100 == 0:
                    log.warning("ignored liveliness token #%d: %s", self.ignored, clip(name, 80))
                return
        self.changed.set()

    @property
    def names(self) -> set[str]:
        with self._lock:
            return set(self._names)

    def undeclare(self) -> None:
        self._sub.undeclare()
