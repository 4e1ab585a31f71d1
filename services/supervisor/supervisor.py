"""The supervisor: runs the service table as child processes, restarts what dies, serves live ops.

Each service is its own ``python -m brooks ...`` process with a log file. A crashed service is
restarted with exponential backoff (0.5 s doubling to 10 s, reset after 30 s of uptime). The
``<ns>/supervisor`` queryable takes list, kill, start, restart, swap and down; requests are handed
to the supervisor's own thread, so no Zenoh callback ever blocks.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import zenoh

from brooks import bus
from brooks.codec import DecodeError, decode, encode
from brooks.messages import Desire, ServiceInfo, SupervisorReply, SupervisorRequest
from brooks.procs import Child
from services.supervisor.table import ServiceSpec, behaviour_spec

log = logging.getLogger("brooks.supervisor")

BACKOFF_MIN_S = 0.5
BACKOFF_MAX_S = 10.0
HEALTHY_AFTER_S = 30.0
SWAP_TIMEOUT_S = 20.0
STOP_ORDER = ("viewer", "behaviour", "arbiter", "mapper", "sim")


@dataclass
class Slot:
    """A table row and its process state."""

    spec: ServiceSpec
    child: Child | None = None
    state: str = "stopped"  # running, stopped (by request), backoff (waiting to restart)
    restarts: int = 0
    backoff_s: float = BACKOFF_MIN_S
    restart_at: float = 0.0


class Supervisor:
    """Owns the children. ``run(stop)`` loops until ``stop`` is set, then shuts all down."""

    def __init__(self, bus_config: bus.BusConfig, table: list[ServiceSpec], log_dir: str | Path):
        self.bus = bus_config
        self.keys = bus_config.keys
        self.log_dir = Path(log_dir)
        self.slots: dict[str, Slot] = {s.name: Slot(s) for s in table}
        self.requests: queue.SimpleQueue = queue.SimpleQueue()
        self.stop = threading.Event()
        self._lock = threading.RLock()

    # process control -----------------------------------------------------------------------
    def _spawn(self, slot: Slot) -> None:
        args = [*slot.spec.args, *self.bus.to_args()]
        slot.child = Child(slot.spec.name, args, self.log_dir / f"{slot.spec.name}.log")
        slot.state = "running"
        log.info("started %s (pid %d)", slot.spec.name, slot.child.pid)

    def start_all(self) -> None:
        for slot in self.slots.values():
            self._spawn(slot)

    def poll(self) -> None:
        """Restart crashed services whose backoff has expired."""
        now = time.monotonic()
        with self._lock:
            for slot in self.slots.values():
                if slot.state == "running" and slot.child and not slot.child.alive():
                    code = slot.child.proc.returncode
                    uptime = now - slot.child.started
                    if uptime > HEALTHY_AFTER_S:
                        slot.backoff_s = BACKOFF_MIN_S
                    slot.state = "backoff"
                    slot.restart_at = now + slot.backoff_s
                    log.warning(
                        "%s exited with %s after %.1f s; restart in %.1f s",
                        slot.spec.name,
                        code,
                        uptime,
                        slot.backoff_s,
                    )
                    slot.backoff_s = min(slot.backoff_s * 2, BACKOFF_MAX_S)
                elif slot.state == "backoff" and now >= slot.restart_at:
                    slot.restarts += 1
                    self._spawn(slot)

    def kill(self, name: str) -> str:
        slot = self._slot(name)
        with self._lock:
            if slot.child:
                slot.child.stop()
            slot.state = "stopped"
        return f"{name} stopped"

    def start(self, name: str) -> str:
        with self._lock:
            slot = self.slots.get(name)
            if slot is None:
                slot = self._new_behaviour_slot(name)
            if slot.state == "running" and slot.child and slot.child.alive():
                return f"{name} is already running"
            self._spawn(slot)
        return f"{name} started"

    def restart(self, name: str) -> str:
        slot = self._slot(name)
        with self._lock:
            if slot.child:
                slot.child.stop()
            slot.restarts += 1
            self._spawn(slot)
        return f"{name} restarted"

    def swap(self, name: str, impl: str, timeout: float = SWAP_TIMEOUT_S) -> str:
        """Make-before-break: start ``impl`` at ``name``'s priority, wait for its first desire,
        then stop ``name``. The new service is named after ``impl``."""
        old = self._slot(name)
        if old.spec.kind != "behaviour":
            raise ValueError(f"{name} is not a behaviour")
        _check_registered(impl)
        robot = old.spec.robot
        priority = old.spec.priority
        if priority is None:
            priority = _default_priority(old.spec.impl)
        new_spec = behaviour_spec(
            impl, robot, seed=zlib.crc32(impl.encode()) % 10_000, priority=priority
        )
        if new_spec.name in self.slots and self.slots[new_spec.name].state == "running":
            raise ValueError(f"{new_spec.name} is already running")
        first = threading.Event()
        key = self.keys.desire(robot, impl)
        with bus.open_session(self.bus) as session:
            sub = session.declare_subscriber(key, lambda s: _set_if_desire(s, first))
            with self._lock:
                slot = Slot(new_spec)
                self.slots[new_spec.name] = slot
                self._spawn(slot)
            answered = first.wait(timeout)
            sub.undeclare()
        if not answered:
            self.kill(new_spec.name)
            raise RuntimeError(f"{impl} did not answer within {timeout:.0f} s; {name} kept")
        with self._lock:
            if old.child:
                old.child.stop()
            del self.slots[name]
        return f"{name} swapped for {new_spec.name} (priority {priority})"

    def table(self) -> list[ServiceInfo]:
        now = time.monotonic()
        rows = []
        with self._lock:
            for slot in self.slots.values():
                alive = slot.child is not None and slot.child.alive()
                state = slot.state if (alive or slot.state != "running") else "exited"
                rows.append(
                    ServiceInfo(
                        name=slot.spec.name,
                        kind=slot.spec.kind,
                        impl=slot.spec.impl,
                        pid=slot.child.pid if alive else 0,
                        state=state,
                        restarts=slot.restarts,
                        uptime_s=(now - slot.child.started) if alive else 0.0,
                    )
                )
        return rows

    def shutdown(self) -> None:
        """Stop every child: viewer and behaviours first, the simulator last."""
        with self._lock:
            for kind in STOP_ORDER:
                for slot in self.slots.values():
                    if slot.spec.kind == kind and slot.child:
                        slot.child.stop()
                        slot.state = "stopped"

    # requests --------------------------------------------------------------------------------
    def handle(self, req: SupervisorRequest) -> SupervisorReply:
        try:
            if req.op == "list":
                return SupervisorReply(ok=True, services=self.table())
            if req.op == "down":
                self.stop.set()
                return SupervisorReply(ok=True, message="shutting down")
            ops = {"kill": self.kill, "start": self.start, "restart": self.restart}
            if req.op in ops:
                return SupervisorReply(
                    ok=True, message=ops[req.op](req.name), services=self.table()
                )
            if req.op == "swap":
                return SupervisorReply(
                    ok=True, message=self.swap(req.name, req.impl), services=self.table()
                )
            return SupervisorReply(ok=False, message=f"unknown op {req.op!r}")
        except (KeyError, ValueError, RuntimeError) as exc:
            return SupervisorReply(ok=False, message=str(exc).strip("'\""))

    def on_query(self, query: zenoh.Query) -> None:
        """Zenoh thread: hand the query over; the supervisor's thread replies."""
        self.requests.put(query)

    def _serve_one(self, query: zenoh.Query) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            reply = self.handle(decode(payload, SupervisorRequest))
        except DecodeError as exc:
            log.warning("rejected supervisor request: %s", exc)
            reply = SupervisorReply(ok=False, message=f"bad request: {exc}")
        query.reply(query.key_expr, encode(reply))
        query.drop()

    def run(self, session: zenoh.Session, on_ready=None) -> None:
        """Serve requests and restart the fallen until ``self.stop`` is set; then shut down."""
        queryable = session.declare_queryable(self.keys.supervisor(), self.on_query)
        token = session.liveliness().declare_token(self.keys.alive("supervisor"))
        try:
            self.start_all()
            if on_ready is not None:
                on_ready(self)
            while not self.stop.is_set():
                try:
                    self._serve_one(self.requests.get(timeout=0.1))
                except queue.Empty:
                    pass
                self.poll()
        finally:
            self.shutdown()
            token.undeclare()
            queryable.undeclare()

    def _slot(self, name: str) -> Slot:
        slot = self.slots.get(name)
        if slot is None:
            raise KeyError(f"no service named {name!r}; have {', '.join(self.slots)}")
        return slot

    def _new_behaviour_slot(self, name: str) -> Slot:
        """``start NAME`` for a registered behaviour not in the table: add it for robot r0."""
        impl, _, robot = name.partition(".")
        _check_registered(impl)
        spec = behaviour_spec(impl, robot or "r0", seed=zlib.crc32(impl.encode()) % 10_000)
        if spec.name != name:
            raise KeyError(f"no service named {name!r}")
        slot = Slot(spec)
        self.slots[name] = slot
        return slot


def _set_if_desire(sample: zenoh.Sample, event: threading.Event) -> None:
    try:
        decode(sample.payload.to_bytes(), Desire)
    except DecodeError:
        return
    event.set()


def _registered() -> list[str]:
    from services.behaviours.base import registered

    return list(registered())


def _check_registered(impl: str) -> None:
    names = _registered()
    if impl not in names:
        raise ValueError(f"{impl!r} is not a registered behaviour; registered: {', '.join(names)}")


def _default_priority(impl: str) -> int:
    from services.behaviours.base import load_behaviour

    return int(load_behaviour(impl).priority)
