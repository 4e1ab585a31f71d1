"""Queries on the bus: asking (``request``, ``fetch``, ``fetch_until``, ``join_robot``) and
answering (``serve``, ``read_request``, ``answer``), each size-limited and never raising on
what a peer sends.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import zenoh

from brooks.codec import DecodeError, decode, encode, max_bytes
from brooks.keys import Keys
from brooks.logs import clip

log = logging.getLogger("brooks.bus")


def request(
    session: zenoh.Session,
    key: str,
    msg: Any = None,
    expected: type | None = None,
    timeout: float = 5.0,
) -> list:
    """Send a request (``msg`` None: no payload) to a queryable; return the decoded replies.

    Every reply counts (several queryables may answer one key expression); replies that do
    not decode are logged and dropped.
    """
    out = []
    payload = encode(msg) if msg is not None else None
    # no consolidation: queryables answering a wildcard (one supervisor per host on
    # <ns>/supervisor/*) reply on the query's key, and Zenoh's default keeps one reply per key
    replies = session.get(
        key, payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE
    )
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            out.append(decode(reply.ok.payload.to_bytes(), expected))
        except DecodeError as exc:
            log.warning("bad reply on %s: %s", key, exc)
    return out


def fetch(session: zenoh.Session, key: str, expected: type, timeout: float = 2.0, on_bad=None):
    """The first reply on ``key`` that decodes as ``expected`` (no payload sent), or None.

    A reply over ``expected``'s size limit is refused before it is copied out; a refused reply
    is logged and passed to ``on_bad(key)`` (a caller's counter). Never raises: a Zenoh error
    while the router is away or the session closes is logged at debug level.
    """
    limit = max_bytes(expected)
    try:
        for reply in session.get(key, timeout=timeout):
            if reply.ok is None:
                continue
            try:
                if len(reply.ok.payload) > limit:  # before copying it out
                    raise DecodeError(f"reply of {len(reply.ok.payload)} bytes, limit {limit}")
                return decode(reply.ok.payload.to_bytes(), expected)
            except DecodeError as exc:
                log.warning("bad reply on %s: %s", clip(key), clip(exc))
                if on_bad is not None:
                    on_bad(key)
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
        """Withdraw the queryable: no more requests reach the handler."""
        self.queryable.undeclare()

    def __getattr__(self, name):
        return getattr(self.queryable, name)
