"""Reaching a running stack from an operator's tool (ctl, record, replay, foxglove).

One place for three questions every such tool asks: is anything listening where the stack should
be (say so at once, not after a connect timeout), which credentials to use when none were given
(the folder `brooks up` made, if it holds this role's secret), and, when those default
credentials are refused by an ``--insecure`` stack, to try once without them.
"""

from __future__ import annotations

import socket
from dataclasses import replace

import zenoh

from brooks.bus import auth
from brooks.bus.auth import CredentialsError
from brooks.bus.config import BusConfig, open_session


def listening(endpoints: list[str]) -> bool:
    """False only when every endpoint is plain TCP and refuses a connection at once (no
    router there: say so now, not after a connect timeout); True otherwise."""
    for endpoint in endpoints:
        proto, _, address = endpoint.partition("/")
        host, _, port = address.split("#")[0].rpartition(":")
        if proto != "tcp" or not port.isdigit():
            return True
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=0.5).close()
            return True
        except ConnectionRefusedError:
            continue
        except OSError:  # unreachable, timed out, unresolved: let Zenoh say
            return True
    return False


def connected(session: zenoh.Session) -> bool:
    """Does ``session`` reach a router or a peer? (A peer-mode session opens even when its
    one link was refused, say for credentials an open router does not take.)"""
    info = session.info
    return bool(list(info.routers_zid()) or list(info.peers_zid()))


def default_credentials(cfg: BusConfig, role: str) -> bool:
    """Fill in ``cfg.credentials`` from the folder `brooks up` made when none were given and
    it holds ``role``'s secret; True when the credentials were not given (a fallback may
    then try without them)."""
    fallback = cfg.credentials is None
    folder = auth.default_dir(cfg.namespace)
    if fallback and auth.has_secret(folder, role):
        cfg.credentials = str(folder)
    return fallback


def open_operator(cfg: BusConfig, fallback: bool) -> zenoh.Session | None:
    """A session that reaches ``cfg``'s router, or None when none is reachable. With
    ``fallback`` (the credentials were found by default), refused credentials are retried
    once without, for an ``--insecure`` stack. Bad credential files raise CredentialsError."""
    if not listening(cfg.connect):
        return None
    try:
        session = open_session(cfg)
    except CredentialsError:
        raise
    except Exception:  # zenoh.ZError: nothing answered in time, or the login was refused
        session = None
    if session is not None and (connected(session) or not (fallback and cfg.credentials)):
        return session
    if session is not None:
        session.close()
    if not (fallback and cfg.credentials):
        return None
    try:
        return open_session(replace(cfg, credentials=None))
    except Exception:
        return None
