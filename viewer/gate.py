"""Who may press the dashboard's buttons: the lock of a dashboard that listens beyond loopback.

On loopback (``--host`` 127.0.0.1, localhost, ::1) every browser may use the buttons: whoever
reaches the page already runs on this machine. Beyond loopback the page is read-only until a
browser's user types the operator's secret (the password in ``operator.secret`` of the stack's
credentials folder); each browser (viser client) unlocks on its own, so one user's secret never
unlocks another's page. Beyond loopback with no operator secret the buttons are always refused.

``Gate`` is pure (no viser, no Zenoh) and thread safe: viser runs GUI callbacks on a thread pool.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import threading

log = logging.getLogger("brooks.viewer")

LOCKED = "read-only: enter the operator secret"
"""The answer to a click from a browser that has not typed the operator's secret."""
NO_OPERATOR = (
    "read-only: this dashboard listens beyond loopback and its credentials folder holds no "
    "operator secret (operator.secret), so its buttons are off"
)
"""The answer to every click beyond loopback when there is no operator secret to type."""


def beyond_loopback(host: str) -> bool:
    """Does binding ``host`` let other machines reach the page? False for ``localhost`` and
    loopback addresses (127.0.0.0/8, ::1), True for anything else (0.0.0.0, a LAN address,
    a host name)."""
    host = host.strip().strip("[]")
    if host.lower() == "localhost":
        return False
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name other than localhost: assume it is reachable
        return True


class Gate:
    """The buttons' lock: ``allowed(client_id)`` says whether a click of that browser acts.

    ``secret``: the operator's password (None: there is none); ``beyond_loopback``: the
    dashboard listens beyond loopback. Counts ``refused`` clicks and ``wrong`` secrets typed.
    """

    def __init__(self, secret: str | None, beyond_loopback: bool):
        self._secret = secret.encode() if secret else None
        self.locked = beyond_loopback
        self._unlocked: set[int] = set()
        self._lock = threading.Lock()
        self.refused = 0
        self.wrong = 0

    @property
    def can_unlock(self) -> bool:
        """Is there a secret a locked browser could type?"""
        return self.locked and self._secret is not None

    def unlock(self, client_id: int, typed: str) -> bool:
        """Unlock ``client_id``'s buttons if ``typed`` is the operator's secret (compared in
        constant time); a wrong one locks that client again. Returns whether it is allowed."""
        if not self.locked:
            return True
        ok = self._secret is not None and hmac.compare_digest(typed.strip().encode(), self._secret)
        with self._lock:
            if ok:
                self._unlocked.add(client_id)
            else:
                self._unlocked.discard(client_id)
                self.wrong += 1
                n = self.wrong
        if not ok:
            log.warning("wrong operator secret from client %d (%d wrong so far)", client_id, n)
        return ok

    def lock(self, client_id: int) -> None:
        """Lock ``client_id`` again (its user pressed "lock", or the browser left)."""
        with self._lock:
            self._unlocked.discard(client_id)

    def allowed(self, client_id: int | None) -> bool:
        """May this browser's click act? Always on loopback; beyond it only once unlocked."""
        if not self.locked:
            return True
        with self._lock:
            return client_id is not None and client_id in self._unlocked

    def refusal(self, client_id: int | None, what: str) -> str | None:
        """None when ``client_id`` may act; else the answer for its user, counted and logged
        (``what``: the button pressed)."""
        if self.allowed(client_id):
            return None
        with self._lock:
            self.refused += 1
            n = self.refused
        log.warning("refused %r from client %s: read-only (%d refused so far)", what, client_id, n)
        return LOCKED if self._secret is not None else NO_OPERATOR

    def state_text(self, client_id: int | None) -> str:
        """One line for a browser: whether its buttons act, and how to unlock them."""
        if not self.locked:
            return "**buttons**: on (the dashboard listens on loopback only)"
        if self._secret is None:
            return "**buttons**: off · " + NO_OPERATOR
        if self.allowed(client_id):
            return "**buttons**: unlocked for this browser"
        return "**buttons**: " + LOCKED + " (operator.secret in the stack's credentials folder)"
