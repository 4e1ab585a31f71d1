"""Waiting for a stack to be ready, and starting a lock-step run only once it is.

In lock-step the simulator waits paused at tick 0; it is resumed once every behaviour, arbiter and
mapper holds its liveliness token, so every run with the same seed sees the same first tick.
"""

from __future__ import annotations

import logging
import time

import zenoh

from brooks import bus
from brooks.keys import Keys
from brooks.messages import Reply, SimControl
from services.supervisor.table import ServiceSpec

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
    return want


def missing(session: zenoh.Session, want: dict[str, set[str]]) -> list[str]:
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
