"""``brooks foxglove``: bridge a running stack to Foxglove, live over its WebSocket protocol
(``--port``, default 8765) and/or into a Foxglove-native MCAP file (``--mcap FILE``).

A read-only client (the viewer's role): it subscribes to the stack's topics and asks the
simulator for the world and each robot's info and the mapper for the map so far, so it joins at
any time; it never holds a controller token, so a lock-step simulator never waits for it. Zenoh
callbacks only decode and queue (``brooks.bus.Inbox``, one per topic, each topic's size limit and
message class enforced); this process's main thread translates (``translate.Translator``) and
sends (``sinks.Sinks``). On SIGTERM or SIGINT it translates what is queued, sends each robot's
last map cloud and closes the MCAP file, which is then complete and readable.

Exit status: 0 after a stop; 1, with one line, when no stack answers within
``CONNECT_TIMEOUT_S``, the WebSocket port is taken or the MCAP file cannot be created; 2 for a
bad flag (``--mcap`` in a missing or read-only folder included).
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from brooks.services.foxglove import shapes
from brooks.services.foxglove.feed import FoxgloveNode
from brooks.services.foxglove.sinks import BindError, Sinks
from brooks.services.foxglove.translate import CLOUD_PERIOD, Translator, topics_of

from brooks import bus, messages, node
from brooks.logs import clip

log = logging.getLogger("brooks.foxglove")

CONNECT_TIMEOUT_S = 2.0
"""s to reach the router before saying that no stack is running."""
LOOPBACK = ("127.0.0.1", "localhost", "::1")
"""Hosts that only this machine reaches."""
PROGRESS_S = 10.0
"""s wall between two progress lines in the log."""


@dataclass
class FoxgloveOptions:
    """The bridge's settings (the cli's flags)."""

    host: str = "127.0.0.1"
    port: int | None = 8765  # WebSocket port; 0: any free one; None: no server (--no-server)
    mcap: Path | None = None  # Foxglove-native MCAP to write
    cloud_period: float = CLOUD_PERIOD  # s of sim time between sends of a robot's map cloud


class Bridge:
    """The main thread's loop: queued Brooks messages through the translator into the sinks."""

    def __init__(self, node_: FoxgloveNode, translator: Translator, sinks: Sinks):
        self.node, self.translator, self.sinks = node_, translator, sinks
        self.received = 0
        self.failed = 0  # messages whose translation or sending raised

    def handle(self, key: str, msg) -> None:
        """Translate one message and send what it becomes."""
        self.received += 1
        if isinstance(msg, messages.Clock):
            self.sinks.time(shapes.nanos(msg.t))
        elif isinstance(msg, messages.WorldInfo):
            log.info("world %s: %d walls, robots %s", clip(msg.name, 80), len(msg.walls) // 4,
                     clip(",".join(msg.robots), 200))  # fmt: skip
        elif isinstance(msg, messages.RobotInfo):
            log.info("%s: info, %d sonars", msg.robot, len(msg.sonar_x))
        elif isinstance(msg, messages.MapSnapshot):
            log.info("%s: snapshot of %d points, %d lines", msg.robot, len(msg.xy) // 2,
                     len(msg.lines) // 4)  # fmt: skip
        for topic, kind in topics_of(msg).items():
            self.sinks.declare(topic, kind)
        for out in self.translator.feed(key, msg):
            self.sinks.log(out)

    def guarded(self, key: str, msg) -> None:
        """``handle``, with a failure counted and logged (the first ten, then every hundredth)
        rather than ending the bridge: a message the translator or the SDK chokes on is
        dropped."""
        try:
            self.handle(key, msg)
        except Exception:
            self.failed += 1
            if self.failed <= 10 or self.failed % 100 == 0:
                log.exception("could not bridge %s (#%d)", clip(key), self.failed)

    def run(self, stop: threading.Event) -> None:
        """Until ``stop``: handle queued messages, resend latched topics to new subscribers,
        log progress; then handle what is left and send the last map clouds."""
        next_progress = time.monotonic() + PROGRESS_S
        while not stop.is_set():
            try:
                self.guarded(*self.node.queue.get(timeout=0.05))
            except queue.Empty:
                pass
            self.sinks.resend()
            if time.monotonic() >= next_progress:
                next_progress += PROGRESS_S
                log.info("%s", self.summary())
        while True:
            try:
                self.guarded(*self.node.queue.get_nowait())
            except queue.Empty:
                break
        for out in self.translator.flush():
            self.sinks.log(out)

    def summary(self) -> str:
        """Messages in and out so far, and what was dropped (and why)."""
        sent, fox = self.sinks.sent, self.node
        dropped = {
            "rejected": fox.rejected,  # the inboxes': undecodable, oversized, wrong key
            "unknown_robot": fox.unknown,
            "queue_full": fox.dropped,
            "failed": self.failed,
            **self.translator.counts,
        }
        dropped = ", ".join(f"{k} {v}" for k, v in dropped.items() if v) or "none"
        return (
            f"{self.received} messages in, {sum(sent.values())} out on {len(sent)} topics; "
            f"dropped: {dropped}"
        )


def say(text: str) -> None:
    """One line for the user, on stderr."""
    print(f"brooks foxglove: {text}", file=sys.stderr, flush=True)


def main(
    bus_cfg: bus.BusConfig,
    options: FoxgloveOptions,
    stop: threading.Event | None = None,
    fallback: bool = False,
) -> int:
    """Bridge until ``stop``; 1 with one line when no stack answers, the WebSocket port cannot
    be bound or the MCAP file cannot be opened."""
    stop = stop or threading.Event()
    try:
        session = bus.open_operator(bus_cfg, fallback)
    except bus.CredentialsError as exc:
        say(str(exc))
        return 1
    if session is None:
        where = ", ".join(bus_cfg.connect) or "(no endpoint)"
        say(
            f"no Brooks stack reachable at {where} (is `brooks up` running? if it used "
            f"--port N, add --connect tcp/127.0.0.1:N)"
        )
        return 1
    with session:
        fox = FoxgloveNode(session, bus_cfg.keys)
        try:
            sinks = Sinks(options.host, options.port, options.mcap)
        except BindError as exc:
            fox.close()
            say(f"{exc} (pick another with --port)")
            return 1
        except (OSError, RuntimeError) as exc:  # the MCAP file could not be created
            fox.close()
            say(f"cannot write {options.mcap}: {clip(exc)}")
            return 1
        if sinks.server is not None and options.host not in LOOPBACK:
            log.warning("serving on %s: anyone who reaches it sees the stack (no login)", sinks.url)
        bridge = Bridge(fox, Translator(options.cloud_period), sinks)
        try:
            with node.tokens(session, bus_cfg.keys.alive("foxglove")):
                where = sinks.url or "no WebSocket server"
                also = f", writing {options.mcap}" if options.mcap else ""
                print(f"brooks foxglove: {where}{also}", flush=True)
                if sinks.app_url:
                    print(f"brooks foxglove: open it in Foxglove: {sinks.app_url}", flush=True)
                asker = threading.Thread(target=fox.ask_loop, args=(stop,), daemon=True)
                asker.start()
                bridge.run(stop)
                fox.close()
                fox.wake.set()
                asker.join(2.0)
        finally:
            sinks.close()
        say(("wrote " + str(options.mcap) + ": " if options.mcap else "") + bridge.summary())
    return 0


def writable_file(text: str) -> Path:
    """An argparse ``type`` for a file to write: its folder must exist and be writable, and it
    must not be a folder (exit 2 otherwise, before anything starts)."""
    path = Path(text).expanduser()
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a folder")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no folder {folder}")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f"{text}: not writable")
    return path


def build_parser() -> argparse.ArgumentParser:
    """The cli's flags: WebSocket address, the MCAP file, the cloud period; log and bus flags."""
    about = (
        "Bridge a running stack to Foxglove: a live WebSocket server (--port) and/or a "
        "Foxglove-native MCAP file (--mcap); docs/recording.md, Foxglove."
    )
    p = node.parser("brooks foxglove", about, "viewer")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument(
        "--port",
        type=node.number(int, 0, 65535),
        default=8765,
        help="Foxglove WebSocket port (default 8765; 0 = any free port)",
    )
    p.add_argument(
        "--mcap",
        type=writable_file,
        metavar="FILE",
        help="also write a Foxglove-native MCAP file (replaced if it exists; closed on SIGTERM)",
    )
    p.add_argument(
        "--no-server", action="store_true", help="no WebSocket server: only write --mcap"
    )
    p.add_argument(
        "--cloud-period",
        type=node.number(float, 0, 3600),
        default=CLOUD_PERIOD,
        help=f"s of sim time between sends of a map's whole point cloud (default {CLOUD_PERIOD})",
    )
    return p


def cli(argv: list[str]) -> int:
    """``brooks foxglove``: parse and check the flags (exit 2 on bad ones), then bridge."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.no_server and args.mcap is None:
        parser.error("--no-server needs --mcap FILE (there would be nowhere to send to)")
    bus_cfg = bus.bus_from_args(args, parser)
    if bus_cfg.connect_timeout is None:
        bus_cfg.connect_timeout = CONNECT_TIMEOUT_S
    fallback = bus.default_credentials(bus_cfg, "viewer")
    options = FoxgloveOptions(
        host=args.host,
        port=None if args.no_server else args.port,
        mcap=args.mcap,
        cloud_period=args.cloud_period,
    )
    return node.run(args, main, bus_cfg, options, fallback=fallback)
