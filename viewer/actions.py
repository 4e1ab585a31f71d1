"""What the dashboard's buttons do: supervisor and simulator requests.

Every request is a Zenoh ``get`` with a short timeout, run from viser's GUI thread pool (never
from a Zenoh callback, never from the render loop; ``brooks.viewer.controls`` shows it pending
first), and answers a one-line text for the user. A behaviour button sends one request: the
service's name comes from the supervisors' tables the dashboard already holds.
On a locked stack the viewer's own role may not ask the supervisors or ``sim/control``, so the
requests go on a session logged in as the operator (``operator_session``) when the credentials
folder holds ``operator.secret``; on an open stack, on the viewer's own session. Several hosts'
supervisors answer one request: ``best_reply`` picks the one that counts.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import zenoh
from brooks.viewer.text import cell

from brooks import bus
from brooks.keys import Keys
from brooks.logs import clip
from brooks.messages import Reply, SimControl, SupervisorReply, SupervisorRequest
from brooks.messages.admin import best_reply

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
        """One supervisor request; the answer that counts (``best_reply``) of every host's
        supervisor, None when none answers."""
        replies = self._ask_supervisors(op, name, impl)
        return best_reply(replies)

    def _ask_supervisors(self, op: str, name: str = "", impl: str = "") -> list[SupervisorReply]:
        """Every supervisor's answer to one request (none on a bus error)."""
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
            return []
        return replies

    def service_name(self, behaviour: str, robot: str = "r0", names=None) -> str:
        """The supervisor's service running ``behaviour`` on ``robot``: ``avoid`` for r0,
        ``avoid.r1`` for r1 (the supervisor's naming); the plain name if none is listed.
        ``names``: the service names already known (the panel's copy of the supervisors'
        tables), else one ``list`` request asks for them."""
        want = behaviour if robot in ("", "r0") else f"{behaviour}.{robot}"
        if names is None:
            names = {s.name for r in self._ask_supervisors("list") for s in (r.services or [])}
        return want if want in names or behaviour not in names else behaviour

    def behaviour(
        self, op: str, behaviour: str, impl: str = "", robot: str = "r0", names=None
    ) -> str:
        """``kill``, ``start``, ``restart`` or ``swap`` (to ``impl``) one robot's behaviour;
        ``names`` as in ``service_name`` (given, the press costs one request, not two)."""
        name = self.service_name(behaviour, robot, names)
        reply = self.supervise(op, name, impl)
        if reply is None:
            return f"{op} {behaviour}: no supervisor answered"
        answer = cell(reply.message, MESSAGE)
        return f"{op} {cell(name)}: {'ok' if reply.ok else 'refused'} {answer}".strip()


def operator_session(bus_cfg: bus.BusConfig):
    """A session logged in as the operator when ``bus_cfg``'s credentials folder holds
    ``operator.secret`` (the caller closes it); None otherwise (an open stack, or a folder
    without the operator's secret: the buttons then use the viewer's own session)."""
    if not bus_cfg.credentials or not bus.auth.has_secret(bus_cfg.credentials, "operator"):
        return None
    try:
        return bus.open_session(replace(bus_cfg, role="operator"))
    except Exception as exc:  # CredentialsError, zenoh.ZError: the router refused it
        log.error("no operator session (%s): the buttons use the viewer's own", clip(exc))
        return None
