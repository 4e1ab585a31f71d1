"""Liveliness of the stack: waiting for it to be ready, and watching each process's token.

In lock-step the simulator waits paused at tick 0; it is resumed once every behaviour, arbiter and
mapper holds its liveliness token, so every run with the same seed sees the same first tick.
``TokenWatch`` tells the supervisor which process has lost its ``<ns>/alive/<process>`` token
(``brooks ps`` then says ``silent``).
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from brooks import bus
from brooks.keys import Keys
from brooks.launch.table import ServiceSpec
from brooks.messages import Reply, SimControl

log = logging.getLogger("brooks.ready")


def expected_tokens(keys: Keys, table: list[ServiceSpec]) -> dict[str, set[str]]:
    """Liveliness key expression -> names that must be live under it."""
    want: dict[str, set[str]] = {keys.alive_all(): {"sim"}}
    for spec in table:
        if spec.kind == "behaviour":
            name = spec.args[spec.args.index("--name") + 1]
            want.setdefault(keys.alive_behaviours(spec.robot), set()).add(name)
        elif spec.kind == "arbiter":
            want.setdefault(keys.alive_controllers(spec.robot), set()).add("arbiter")
        elif spec.kind == "mapper":
            want[keys.alive_all()].add(f"mapper.{spec.robot}")
        elif spec.kind == "recorder":  # a lock-step run is recorded from its first tick
            want[keys.alive_all()].add("recorder")
    return want


def missing(session: zenoh.Session, want: dict[str, set[str]]) -> list[str]:
    """The liveliness tokens of ``want`` (``expected_tokens``) that are not live now."""
    out = []
    for key, names in want.items():
        have = bus.alive_names(session, key, timeout=1.0)
        out += [f"{key.rsplit('/', 1)[0]}/{n}" for n in sorted(names - have)]
    return out


def wait_ready(
    session: zenoh.Session, keys: Keys, table: list[ServiceSpec], timeout: float = 60.0, stop=None
) -> bool:
    """Block until every expected token is live; False on timeout (logs what is missing)."""
    want = expected_tokens(keys, table)
    deadline = time.monotonic() + timeout
    lacking = []
    while time.monotonic() < deadline and not (stop and stop.is_set()):
        lacking = missing(session, want)
        if not lacking:
            return True
        time.sleep(0.2)
    log.error("stack not ready after %.0f s; missing %s", timeout, ", ".join(lacking))
    return False


def sim_control(
    session: zenoh.Session, keys: Keys, op: str, timeout: float = 5.0, **kwargs
) -> Reply | None:
    """Send ``SimControl(op)`` (pause, resume, reset, ...) to the simulator; its Reply, or None
    if none came within ``timeout`` s."""
    replies = bus.request(
        session, keys.sim_control(), SimControl(op=op, **kwargs), Reply, timeout=timeout
    )
    return replies[0] if replies else None


def resume_when_ready(
    session: zenoh.Session, keys: Keys, table: list[ServiceSpec], timeout: float = 60.0, stop=None
) -> bool:
    """Wait for the stack, then resume the simulator; True once it accepted."""
    if not wait_ready(session, keys, table, timeout, stop):
        return False
    reply = None
    for _ in range(20):  # a queryable can lag its process's liveliness token by a moment
        reply = sim_control(session, keys, "resume", timeout=2.0)
        if reply is not None:
            break
        time.sleep(0.25)
    if reply is None or not reply.ok:
        log.error("simulator did not accept resume: %s", reply)
        return False
    log.info("stack ready; simulation resumed")
    return True


SILENT_GRACE_S = 10.0
"""s after a process starts before a missing token counts (start-up: imports, joining)."""
SILENT_AFTER_S = 3.0
"""s a token must have been absent for its process to be ``silent`` (over the 2 s lease)."""


class TokenWatch:
    """One liveliness subscriber on ``<ns>/alive/*``: when each wanted token came or went.

    Only names in ``wanted`` (the supervisor's own process names, replaced whole when its table
    changes) are kept, so tokens declared by anyone else on the bus cost nothing.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, wanted=frozenset()):
        self.wanted: frozenset[str] = frozenset(wanted)
        self._lock = threading.Lock()
        self._present: dict[str, bool] = {}
        self._since: dict[str, float] = {}  # monotonic time of the last change
        self._sub = session.liveliness().declare_subscriber(
            keys.alive_all(), self._on, history=True
        )

    def _on(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        if name not in self.wanted:
            return
        present = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            self._present[name] = present
            self._since[name] = time.monotonic()
            for old in [n for n in self._present if n not in self.wanted]:
                del self._present[old], self._since[old]

    def silent(self, name: str, started: float, now: float | None = None) -> bool:
        """True if the token of process ``name`` (started at monotonic ``started``) has been
        absent for over ``SILENT_AFTER_S`` counted from the end of its first ``SILENT_GRACE_S``
        (a process that never declares it is silent 13 s after it started)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            if self._present.get(name, False):
                return False
            absent_since = max(self._since.get(name, started), started + SILENT_GRACE_S)
        return now - absent_since > SILENT_AFTER_S

    def undeclare(self) -> None:
        """Drop the liveliness subscriber."""
        self._sub.undeclare()
