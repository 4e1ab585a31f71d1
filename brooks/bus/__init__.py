"""The one Zenoh helper every service uses: config from CLI flags, sessions, typed pub/sub/query.

Services take a ``BusConfig`` (where the router is, which namespace); ``open_session`` turns it
into a session. ``Inbox`` decodes samples on Zenoh's thread into a queue and counts and logs
what it rejects, so a malformed message never reaches a service's logic. Every caller writes
``from brooks import bus`` and ``bus.X``; the parts live in ``config`` (flags, Zenoh config,
sessions, publishers), ``inbox``, ``query`` (ask and answer), ``liveliness``, ``auth``
(credentials, access control) and ``reach`` (an operator tool finding a running stack).
"""

from brooks.bus import auth
from brooks.bus.auth import CredentialsError
from brooks.bus.config import (
    DEFAULT_PORT,
    LEASE_MS,
    LIMITS,
    MAX_MESSAGE,
    RUNTIME,
    BusConfig,
    add_bus_args,
    bus_from_args,
    client_bus,
    open_session,
    peer_bus,
    publisher,
    put,
    router_bus,
    zenoh_config,
)
from brooks.bus.inbox import Inbox
from brooks.bus.liveliness import MAX_TOKENS, Liveliness, alive_names
from brooks.bus.query import (
    MAX_REQUEST,
    Served,
    answer,
    fetch,
    fetch_until,
    join_robot,
    read_request,
    request,
    serve,
)
from brooks.bus.reach import connected, default_credentials, listening, open_operator
from brooks.codec import DecodeError, decode, encode

__all__ = [
    "DEFAULT_PORT",
    "LEASE_MS",
    "LIMITS",
    "MAX_MESSAGE",
    "MAX_REQUEST",
    "MAX_TOKENS",
    "RUNTIME",
    "BusConfig",
    "CredentialsError",
    "DecodeError",
    "Inbox",
    "Liveliness",
    "Served",
    "add_bus_args",
    "alive_names",
    "answer",
    "auth",
    "bus_from_args",
    "client_bus",
    "connected",
    "decode",
    "default_credentials",
    "encode",
    "fetch",
    "fetch_until",
    "join_robot",
    "listening",
    "open_operator",
    "open_session",
    "peer_bus",
    "publisher",
    "put",
    "read_request",
    "request",
    "router_bus",
    "serve",
    "zenoh_config",
]
