"""How a process joins the bus: ``BusConfig`` (where the router is, which namespace), its CLI
flags, the Zenoh config every Brooks process gets (thread layout, lease, limits), sessions and
publishers.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass, field
from typing import Any

import zenoh

from brooks.bus import auth
from brooks.codec import encode
from brooks.keys import DEFAULT_NAMESPACE, Keys, check_namespace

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
    credentials: str | None = None  # folder of the stack's secrets (brooks.bus.auth); None: open
    role: str = ""  # the auth role a client logs in as (sim, behaviour, ..., operator)
    tls_root_ca: str | None = None  # PEM file of the CA that signed a tls/ router's certificate

    @property
    def keys(self) -> Keys:
        """The key builder of this config's namespace."""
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
        if self.credentials:
            args += ["--credentials", str(self.credentials)]
        if self.tls_root_ca:
            args += ["--tls-root-ca", str(self.tls_root_ca)]
        return args


def add_bus_args(parser: argparse.ArgumentParser, role: str = "") -> None:
    """Add the shared Zenoh flags (as in zenoh-python's examples); ``role``: the auth role
    this program logs in as when given ``--credentials``."""
    parser.set_defaults(bus_role=role)
    g = parser.add_argument_group("zenoh")
    g.add_argument(
        "--credentials",
        default=None,
        metavar="DIR",
        help="log in with this stack's credentials folder (docs/deployment.md)",
    )
    g.add_argument(
        "--tls-root-ca",
        default=None,
        metavar="PEM",
        help="trust this CA for tls/ endpoints (scripts/make-tls.sh makes one)",
    )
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
        credentials=args.credentials,
        role=getattr(args, "bus_role", ""),
        tls_root_ca=_tls_file(args.tls_root_ca, parser),
    )


def _tls_file(path: str | None, parser: argparse.ArgumentParser) -> str | None:
    """``path`` made absolute (children run elsewhere); exit 2 if it is not a file."""
    if path is None:
        return None
    if not os.path.isfile(path):
        parser.error(f"--tls-root-ca {path}: no such file")
    return os.path.abspath(path)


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
    if bus.tls_root_ca:
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(bus.tls_root_ca))
    if bus.credentials:  # CredentialsError (file and reason) if a secret is missing or open
        if bus.mode == "router":
            settings = auth.router_settings(bus.credentials, bus.namespace)
        else:
            settings = auth.client_settings(bus.credentials, bus.role)
        for key, value in settings.items():
            conf.insert_json5(key, value)
    for key, value in bus.overrides.items():
        conf.insert_json5(key, value)
    return conf


def router_bus(
    port: int, namespace: str = DEFAULT_NAMESPACE, credentials: str | None = None
) -> BusConfig:
    """Config of an embedded router listening on 127.0.0.1:port (locked when given the
    stack's ``credentials`` folder)."""
    return BusConfig(
        connect=[],
        listen=[f"tcp/127.0.0.1:{port}"],
        mode="router",
        namespace=namespace,
        credentials=credentials,
    )


def client_bus(
    port: int, namespace: str = DEFAULT_NAMESPACE, credentials: str | None = None, role: str = ""
) -> BusConfig:
    """Config of a client of the router at 127.0.0.1:port (logged in as ``role`` when given
    ``credentials``)."""
    return BusConfig(
        connect=[f"tcp/127.0.0.1:{port}"], namespace=namespace, credentials=credentials, role=role
    )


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
