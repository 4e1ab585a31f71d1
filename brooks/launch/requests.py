"""The supervisor's request desk: ``<ns>/supervisor`` queries in, ``SupervisorReply`` out.

Queries arrive on a Zenoh thread and are only queued there (``Requests.on_query``), so no Zenoh
callback ever blocks; the supervisor's own thread takes them one at a time (``serve``) and does
the work. Every request is answered: a bad one with ``ok=False`` and a short reason, never an
exception, and a reply never exceeds ``SupervisorReply``'s size limit (a huge table is cut).
"""

from __future__ import annotations

import logging
import queue
from dataclasses import replace

import zenoh

from brooks import bus
from brooks.codec import DecodeError, encode, max_bytes
from brooks.launch.table import check_name, parse_params
from brooks.logs import clip
from brooks.messages import SupervisorReply, SupervisorRequest

log = logging.getLogger("brooks.supervisor")

MAX_QUEUED = 64
"""Requests waiting for the supervisor's thread; more are answered "busy" at once."""
OPS = ("list", "kill", "start", "restart", "swap", "down")


def handle(sup, req: SupervisorRequest) -> SupervisorReply:
    """Carry out one request on supervisor ``sup``; never raises: every failure is
    ``ok=False`` and a short reason."""
    host = getattr(sup, "host", "")
    try:
        return replace(_handle(sup, req), host=host)
    except KeyError as exc:  # not a service of this host's: another supervisor may own it
        text = exc.args[0] if exc.args else str(exc)
        return SupervisorReply(ok=False, message=clip(text), host=host, owner=False)
    except (ValueError, RuntimeError) as exc:
        text = exc.args[0] if exc.args else str(exc)
        return SupervisorReply(ok=False, message=clip(text), host=host)
    except Exception as exc:  # a bug or an OS error must not take the stack down
        log.exception("supervisor request %s failed", clip(req.op, 40))
        return SupervisorReply(ok=False, message=f"error: {clip(exc)}", host=host)


def _handle(sup, req: SupervisorRequest) -> SupervisorReply:
    if req.op not in OPS:
        return SupervisorReply(
            ok=False, message=f"unknown op {clip(req.op, 40)!r}; ops: {', '.join(OPS)}"
        )
    if req.op == "list":
        return fit(SupervisorReply(ok=True, services=sup.table()))
    if req.op == "down":
        sup.stop.set()
        return SupervisorReply(ok=True, message="shutting down")
    check_name(req.name, "service name")
    if req.op == "kill":
        message = sup.kill(req.name)
    elif req.op == "restart":
        message = sup.restart(req.name)
    elif req.op == "start":
        message = sup.start(req.name, parse_params(req.params))
    else:
        message = sup.swap(req.name, req.impl)
    return fit(SupervisorReply(ok=True, message=message, services=sup.table()))


def fit(reply: SupervisorReply) -> SupervisorReply:
    """``reply`` with table rows dropped until it is within SupervisorReply's size limit."""
    limit = max_bytes(SupervisorReply) - 512
    rows = list(reply.services or [])
    while rows and len(encode(reply)) > limit:
        rows = rows[: len(rows) * 3 // 4]
        reply = replace(
            reply, message=f"{reply.message} (table cut to {len(rows)} rows)".strip(), services=rows
        )
    return reply


class Requests:
    """The queue between Zenoh's thread and the supervisor's: ``on_query`` puts, ``serve``
    takes one and answers it."""

    def __init__(self, sup):
        self.sup = sup
        self.queue: queue.Queue = queue.Queue(MAX_QUEUED)

    def on_query(self, query: zenoh.Query) -> None:
        """Zenoh thread: hand the query over (or answer "busy" when the queue is full)."""
        try:
            self.queue.put_nowait(query)
        except queue.Full:
            bus.answer(query, SupervisorReply(ok=False, message="supervisor busy; try again"))

    def serve(self, timeout: float) -> None:
        """Supervisor thread: answer the next query, waiting at most ``timeout`` s for one."""
        try:
            query = self.queue.get(timeout=timeout)
        except queue.Empty:
            return
        try:
            req = bus.read_request(query, SupervisorRequest)
        except DecodeError as exc:
            log.warning("rejected supervisor request: %s", clip(exc))
            reply = SupervisorReply(ok=False, message=f"bad request: {clip(exc)}")
        except Exception as exc:  # zenoh errors reading the payload
            reply = SupervisorReply(ok=False, message=f"bad request: {clip(exc)}")
        else:
            reply = handle(self.sup, req)
        bus.answer(query, reply)
        try:
            query.drop()
        except Exception:  # already gone
            pass
