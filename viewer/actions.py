"""What the dashboard's buttons do: supervisor and simulator requests.

Every request is a Zenoh ``get`` with a short timeout, run from viser's GUI thread pool (never
from a Zenoh callback, never from the render loop), and answers a one-line text for the user.
"""

from __future__ import annotations

import logging

import zenoh
from brooks.viewer.text import cell

from brooks import bus
from brooks.keys import Keys
from brooks.messages import Reply, SimControl, SupervisorReply, SupervisorRequest

log = logging.getLogger("brooks.viewer")

TIMEOUT = 2.0
"""s to wait for a supervisor or simulator answer."""
MESSAGE = 200
"""Characters of an answer's message shown to the user (clipped, markdown escaped)."""


class Actions:
    """Sends the dashboard's requests on ``session``."""

    def __init__(self, session: zenoh.Session, keys: Keys, timeout: float = TIMEOUT):
        self.session, self.keys, self.timeout = session, keys, timeout

    def sim(self, op: str) -> str:
        """``pause``, ``resume`` or ``reset`` the simulation; returns the answer as text."""
        try:
            replies = bus.request(
                self.session,
                self.keys.sim_control(),
                SimControl(op=op),
                Reply,
                timeout=self.timeout,
            )
        except zenoh.ZError as exc:
            return f"sim {op}: {exc}"
        if not replies:
            return f"sim {op}: no simulator answered"
        r = replies[0]
        return f"sim {op}: {'ok' if r.ok else 'refused'} {cell(r.message, MESSAGE)}".strip()

    def supervise(self, op: str, name: str = "", impl: str = "") -> SupervisorReply | None:
        """One supervisor request; None when no supervisor answers."""
        try:
            replies = bus.request(
                self.session,
                self.keys.supervisor(),
                SupervisorRequest(op=op, name=name, impl=impl),
                SupervisorReply,
                timeout=self.timeout,
            )
        except zenoh.ZError as exc:
            log.warning("supervisor %s failed: %s", op, exc)
            return None
        return replies[0] if replies else None

    def service_name(self, behaviour: str, robot: str = "r0") -> str:
        """The supervisor's service running ``behaviour`` on ``robot``: ``avoid`` for r0,
        ``avoid.r1`` for r1 (the supervisor's naming); the plain name if none is listed."""
        want = behaviour if robot in ("", "r0") else f"{behaviour}.{robot}"
        reply = self.supervise("list")
        names = {s.name for s in (reply.services or [])} if reply is not None else set()
        return want if want in names or behaviour not in names else behaviour

    def behaviour(self, op: str, behaviour: str, impl: str = "", robot: str = "r0") -> str:
        """``kill``, ``start``, ``restart`` or ``swap`` (to ``impl``) one robot's behaviour."""
        name = self.service_name(behaviour, robot)
        reply = self.supervise(op, name, impl)
        if reply is None:
            return f"{op} {behaviour}: no supervisor answered"
        answer = cell(reply.message, MESSAGE)
        return f"{op} {cell(name)}: {'ok' if reply.ok else 'refused'} {answer}".strip()
