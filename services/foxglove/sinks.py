"""Where the bridge's Foxglove messages go: a Foxglove WebSocket server (live), a
Foxglove-native MCAP file, or both.

Each sink has its own ``foxglove.Context`` (the SDK's binding of channels to sinks), so that
what is sent again to a newly subscribed WebSocket client (the walls, the map, the body: the
latched topics of ``translate.LATCHED``) goes to that server only and never doubles a message in
the file: the MCAP holds each translated message exactly once. Channels are declared when a
WorldInfo or RobotInfo announces them (``translate.topics_of``), or on a topic's first message,
with the well-known schema of its message class (``foxglove.channels``) or, for a dict, a JSON
channel with the named jsonschema.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from pathlib import Path

import foxglove
import foxglove.channels
from brooks.services.foxglove.translate import JSON_SCHEMAS, Out
from foxglove.websocket import Capability, ServerListener

log = logging.getLogger("brooks.foxglove")


class BindError(RuntimeError):
    """The WebSocket server could not listen (the port is taken, the host is not local)."""


class _Listener(ServerListener):
    """Notes which topic a WebSocket client just subscribed to (called on the SDK's thread)."""

    def __init__(self, sinks: Sinks):
        self.sinks = sinks

    def on_subscribe(self, client, channel) -> None:
        """A client subscribed: its topic's latched message goes out again (``resend``)."""
        with self.sinks.lock:
            self.sinks.subscribed.add(channel.topic)


class Sinks:
    """The WebSocket server on ``host:port`` (``port`` None: no server; 0: any free port) and
    the MCAP writer on ``mcap`` (None: no file). ``sent`` counts messages by topic."""

    def __init__(self, host: str = "127.0.0.1", port: int | None = 8765, mcap: Path | None = None):
        self.host = host
        self.lock = threading.Lock()
        self.subscribed: set[str] = set()  # topics a client subscribed to since the last resend
        self.latched: dict[str, Out] = {}
        self.channels: dict[tuple[int, str], object] = {}
        self.sent: Counter = Counter()
        self.contexts: list[foxglove.Context] = []
        self.server = self.writer = None
        self.ws_context = self.mcap_context = None
        if port is not None:
            self.ws_context = foxglove.Context()
            try:
                self.server = foxglove.start_server(
                    name="brooks",
                    host=host,
                    port=port,
                    context=self.ws_context,
                    server_listener=_Listener(self),
                    capabilities=[Capability.Time],
                )
            except RuntimeError as exc:  # FoxgloveError: Failed to bind port: ... in use
                raise BindError(f"cannot listen on {host}:{port}: {exc}") from None
            self.contexts.append(self.ws_context)
        if mcap is not None:
            self.mcap_context = foxglove.Context()
            try:
                self.writer = foxglove.open_mcap(
                    str(mcap), allow_overwrite=True, context=self.mcap_context
                )
            except Exception:
                self.close()
                raise
            self.contexts.append(self.mcap_context)

    @property
    def port(self) -> int | None:
        """The port the WebSocket server listens on (the real one when asked for 0)."""
        return None if self.server is None else self.server.port

    @property
    def url(self) -> str | None:
        """Where Foxglove connects: ``ws://host:port``."""
        return None if self.server is None else f"ws://{self.host}:{self.port}"

    @property
    def app_url(self) -> str | None:
        """The Foxglove web app's address that opens this server as its data source."""
        return None if self.server is None else self.server.app_url()

    def _channel(self, context: foxglove.Context, topic: str, kind: str):
        """The topic's channel in ``context`` (``kind``: a Foxglove message class name, or a
        JSON schema's name in ``JSON_SCHEMAS``), made on first use."""
        key = (id(context), topic)
        channel = self.channels.get(key)
        if channel is None:
            if kind in JSON_SCHEMAS:
                channel = foxglove.Channel(topic, schema=JSON_SCHEMAS[kind], context=context)
            else:
                channel = getattr(foxglove.channels, f"{kind}Channel")(topic, context=context)
            self.channels[key] = channel
        return channel

    def declare(self, topic: str, kind: str) -> None:
        """Make the topic's channel in every sink now, before its first message: a WebSocket
        client sees it advertised and can subscribe before the run starts."""
        for context in self.contexts:
            self._channel(context, topic, kind)

    def log(self, out: Out) -> None:
        """Send one message to every sink; a latched one is kept for later subscribers."""
        for context in self.contexts:
            self._channel(context, out.topic, out.kind).log(out.message, log_time=out.log_time)
        self.sent[out.topic] += 1
        if out.latched and self.ws_context is not None:
            self.latched[out.topic] = out

    def resend(self) -> int:
        """Send the latched message of each topic a client subscribed to since the last call
        again, to the WebSocket server only; how many were sent."""
        with self.lock:
            topics, self.subscribed = self.subscribed, set()
        n = 0
        for topic in sorted(topics):
            out = self.latched.get(topic)
            if out is not None and self.ws_context is not None:
                self._channel(self.ws_context, out.topic, out.kind).log(
                    out.message, log_time=out.log_time
                )
                n += 1
        return n

    def time(self, log_time: int) -> None:
        """Tell WebSocket clients the sim time (ns): Foxglove's live clock follows it."""
        if self.server is not None:
            self.server.broadcast_time(log_time)

    def close(self) -> None:
        """Finish the MCAP file (its summary and index are written now) and stop the server."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None
