"""Requests and replies of the control queryables (simulator and supervisor)."""

from __future__ import annotations

from dataclasses import field

from brooks.codec import message


@message
class SimControl:
    """Ask the simulator to ``pause``, ``resume``, ``reset``, ``teleport`` or report ``status``."""

    op: str
    robot: str = ""
    x: float = 0.0  # m, for teleport
    y: float = 0.0
    theta: float = 0.0  # rad


@message
class Reply:
    """Answer to a control request."""

    ok: bool
    message: str = ""


@message
class ServiceInfo:
    """One row of the supervisor's service table."""

    name: str
    kind: str  # "sim", "behaviour", "arbiter", "mapper", "viewer"
    impl: str  # for behaviours, the registered behaviour name it runs
    pid: int  # 0 when not running
    state: (
        str  # running, stopped, backoff, exited, stalled (stopped by a signal), silent (no token)
    )
    restarts: int
    uptime_s: float
    host: str = ""  # the supervisor (``brooks up --host``) that runs it


@message
class SupervisorRequest:
    """``list``, ``kill``, ``start``, ``restart``, ``swap`` (name -> impl) or ``down``.

    ``params`` (``start`` only): the behaviour's ``KEY=VALUE`` parameters, as ``--param``."""

    op: str
    name: str = ""
    impl: str = ""
    params: list[str] = field(default_factory=list)


@message
class SupervisorReply:
    """The supervisor's answer: ok, a message and, for ``list``, every service's row."""

    ok: bool
    message: str = ""
    services: list[ServiceInfo] | None = None
    host: str = ""  # the supervisor that answers
    owner: bool = True  # False: the named service is not this supervisor's (another host's)


def best_reply(replies: list[SupervisorReply]) -> SupervisorReply | None:
    """The answer that counts when several supervisors (one per host) answer one request: an
    ``ok`` one from the owner of the service, else the owner's refusal, else any refusal."""
    for test in (lambda r: r.ok and r.owner, lambda r: r.owner, lambda r: True):
        for r in replies:
            if test(r):
                return r
    return None
