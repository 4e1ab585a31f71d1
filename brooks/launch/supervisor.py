"""The supervisor: runs the service table as child processes, restarts what dies, serves live ops.

Each service is its own ``python -m brooks ...`` process with a log file named after its row
(``<log_dir>/<service>.log``; a name is checked before any file is named after it). A crashed
service is restarted with exponential backoff (0.5 s doubling to 10 s, reset after 30 s of
uptime). The ``<ns>/supervisor/<host>`` queryable takes list, kill, start, restart, swap and
down (brooks/launch/requests.py: queued on Zenoh's thread, carried out on the supervisor's,
every request answered). Names must be rows of the table, or a registered behaviour on a robot
whose behaviours this host runs. Each host of a stack runs its own supervisor for its own rows
(``brooks up --services``); each publishes its table on ``<ns>/services/<host>`` every second.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from brooks import bus
from brooks.codec import DecodeError, decode
from brooks.launch.groups import Groups
from brooks.launch.ready import TokenWatch, resume_when_ready
from brooks.launch.requests import Requests, fit, handle
from brooks.launch.table import (
    ServiceSpec,
    arbiter_required,
    behaviour_spec,
    check_name,
    check_params,
    check_registered,
    new_behaviour_spec,
    process_name,
    row_priority,
    started_seed,
    with_params,
)
from brooks.logs import clip
from brooks.messages import Desire, ServiceInfo, SupervisorReply, SupervisorRequest
from brooks.procs import Child

log = logging.getLogger("brooks.supervisor")

BACKOFF_MIN_S = 0.5
BACKOFF_MAX_S = 10.0
HEALTHY_AFTER_S = 30.0
SWAP_TIMEOUT_S = 20.0
STOP_ORDER = ("viewer", "foxglove", "behaviour", "arbiter", "recorder", "mapper", "sim")
"""Kinds in the order ``shutdown`` stops them; the recorder before the mappers, whose final
maps it asks for as it stops, and the simulator (a lock-step run is paused by then)."""
TABLE_PERIOD_S = 1.0
"""s between two publications of the service table."""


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
    """Owns the children. ``run(session)`` serves requests and restarts the fallen until
    ``self.stop`` is set, then shuts them all down."""

    def __init__(
        self,
        bus_config: bus.BusConfig,
        table: list[ServiceSpec],
        log_dir: str | Path,
        host: str = "local",
        stack: list[ServiceSpec] | None = None,
    ):
        """``table``: this host's rows; ``stack``: every host's (default ``table``), which a
        lock-step simulator waits for before it is resumed."""
        self.bus_cfg = bus_config
        self.keys = bus_config.keys
        self.log_dir = Path(log_dir)
        self.host = check_name(host, "host name")
        for spec in table:
            check_name(spec.name, "service name")
        self.slots: dict[str, Slot] = {s.name: Slot(s) for s in table}
        self.stack = list(stack if stack is not None else table)
        # a behaviour started live joins a robot whose behaviours or arbiter run on this host
        self.robots = sorted(
            {s.robot for s in table if s.robot and s.kind in ("behaviour", "arbiter")},
            key=_robot_order,
        )
        self.requests = Requests(self)
        self.groups = Groups(self)  # fleet processes (groups.py): rows served by one child
        self.stop = threading.Event()
        self.watch: TokenWatch | None = None  # set by run(); None: no ``silent`` state
        self.session: zenoh.Session | None = None  # set by run() once the stack has started
        self._lock = threading.RLock()

    # process control -----------------------------------------------------------------------
    def store_path(self, spec: ServiceSpec) -> Path:
        """A mapper's durable map file: ``<log_dir>/<service name>.map``."""
        return self.log_dir / f"{check_name(spec.name, 'service name')}.map"

    def _spawn(self, slot: Slot) -> None:
        name = check_name(slot.spec.name, "service name")
        if self.groups.spawn(slot):  # a fleet process's row: its unit is served there
            self._update_wanted()
            return
        args = [*slot.spec.args]
        if slot.spec.kind == "mapper":
            args += ["--store", str(self.store_path(slot.spec))]
        args += self.bus_cfg.to_args()
        slot.child = Child(name, args, self.log_dir / f"{name}.log")
        slot.state = "running"
        self._update_wanted()
        log.info("started %s (pid %d)", name, slot.child.pid)
        if slot.spec.kind == "sim" and self.session is not None and "lockstep" in args:
            # a lock-step sim starts paused: resume one started into a running stack
            running = [s.spec for s in self.slots.values() if s.state == "running"]
            here = {s.spec.name for s in self.slots.values()}
            running += [s for s in self.stack if s.name not in here]  # other hosts' rows
            resume = (self.session, self.keys, running, 120.0, self.stop)
            threading.Thread(target=resume_when_ready, args=resume, daemon=True).start()

    def _update_wanted(self) -> None:
        if self.watch is not None:
            self.watch.wanted = frozenset(process_name(s.spec) for s in self.slots.values())

    def start_all(self) -> None:
        """Start every row; a new stack is a new map and a new recording, so each mapper's
        store and the recorder's file are deleted first (a restart later keeps them: a
        restarted recorder writes ``FILE-1.mcap`` beside the first, ``--no-clobber``)."""
        for slot in self.slots.values():
            if slot.spec.kind == "mapper":
                self.store_path(slot.spec).unlink(missing_ok=True)
            elif slot.spec.kind == "recorder" and "-o" in slot.spec.args:
                Path(slot.spec.args[slot.spec.args.index("-o") + 1]).unlink(missing_ok=True)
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
                    try:
                        self._spawn(slot)
                    except OSError as exc:  # no log file, no fork: try again later
                        log.error("cannot start %s: %s", slot.spec.name, clip(exc))
                        slot.state = "backoff"
                        slot.restart_at = now + slot.backoff_s

    def kill(self, name: str) -> str:
        """Stop service ``name`` and keep it stopped (no restart) until asked to start."""
        slot = self._slot(name)
        with self._lock:
            self._stop_child(slot)
            slot.state = "stopped"
        return f"{name} stopped"

    def _stop_child(self, slot: Slot) -> None:
        """Stop the row's process, or, for a fleet process's row, only its unit."""
        if not self.groups.stop(slot) and slot.child:
            slot.child.stop()

    def start(self, name: str, params: dict[str, str] | None = None) -> str:
        """Start a stopped row, or a registered behaviour on one of the stack's robots.

        ``params`` (KEY -> VALUE text, as ``--param``) replace the row's values for those keys;
        they are checked by building the behaviour here first, so a bad one is refused, not
        restarted for ever."""
        with self._lock:
            slot = self.slots.get(name)
            new = slot is None
            if new:
                slot = Slot(new_behaviour_spec(name, self.robots))
            running = slot.state == "running" and slot.child and slot.child.alive()
            if running and params:
                raise ValueError(
                    f"{name} is running; `brooks kill {name}` first to change its parameters"
                )
            if running:
                return f"{name} is already running"
            if params:
                if slot.spec.kind != "behaviour":
                    raise ValueError(f"{name} is a {slot.spec.kind}; only behaviours take --param")
                spec = with_params(slot.spec, params)
                check_params(spec)
                slot.spec = spec
            if new:
                self.slots[name] = slot
            self._spawn(slot)
        return f"{name} started" + (f" with {_show(params)}" if params else "")

    def restart(self, name: str) -> str:
        """Stop service ``name`` (if it runs) and start it again at once."""
        slot = self._slot(name)
        with self._lock:
            self._stop_child(slot)
            slot.restarts += 1
            self._spawn(slot)
        return f"{name} restarted"

    def swap(self, name: str, impl: str, timeout: float = SWAP_TIMEOUT_S) -> str:
        """Make-before-break: start ``impl`` at ``name``'s priority, wait for its first desire,
        then stop ``name``. The new service is named after ``impl`` and runs with its class's
        default parameters. Refused for a required behaviour (the robot would stop)."""
        old = self._slot(name)
        if old.spec.kind != "behaviour":
            raise ValueError(f"{name} is not a behaviour")
        check_registered(impl)
        check_name(impl, "behaviour")
        robot = old.spec.robot
        old_name = old.spec.args[old.spec.args.index("--name") + 1]
        if old_name in self._required(robot):
            raise ValueError(
                f"{name} is required by {robot}'s arbiter (--require): without it the robot "
                f"stops, so it cannot be swapped out; start {impl} beside it instead"
            )
        priority = row_priority(old.spec)
        new_spec = behaviour_spec(impl, robot, seed=started_seed(impl), priority=priority)
        if new_spec.name in self.slots and self.slots[new_spec.name].state == "running":
            raise ValueError(f"{new_spec.name} is already running")
        first = threading.Event()
        key = self.keys.desire(robot, impl)
        with bus.open_session(self.bus_cfg) as session:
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
            self._stop_child(old)
            del self.slots[name]
            self._update_wanted()
        return f"{name} swapped for {new_spec.name} (priority {priority})"

    def state_of(self, slot: Slot, now: float) -> str:
        """``running``, ``stalled`` (stopped by a signal), ``silent`` (its liveliness token has
        been gone for over 3 s after its first 10 s), ``exited``, ``stopped`` or ``backoff``."""
        child = slot.child
        if slot.state != "running":
            return slot.state
        if child is None or not child.alive():
            return "exited"
        if child.stopped():
            return "stalled"
        watch = self.watch
        if watch is not None and watch.silent(process_name(slot.spec), child.started, now):
            return "silent"
        return "running"

    def table(self) -> list[ServiceInfo]:
        """The rows of ``brooks ps``: name, kind, impl, pid, state, restarts, uptime."""
        now = time.monotonic()
        rows = []
        with self._lock:
            for slot in self.slots.values():
                alive = slot.child is not None and slot.child.alive()
                rows.append(
                    ServiceInfo(
                        name=slot.spec.name,
                        kind=slot.spec.kind,
                        impl=slot.spec.impl,
                        pid=slot.child.pid if alive else 0,
                        state=self.state_of(slot, now),
                        restarts=slot.restarts,
                        uptime_s=(now - slot.child.started) if alive else 0.0,
                        host=self.host,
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

    def handle(self, req: SupervisorRequest) -> SupervisorReply:
        """Carry out one request (brooks/launch/requests.py); never raises."""
        return handle(self, req)

    def run(self, session: zenoh.Session, on_ready=None) -> None:
        """Serve requests and restart the fallen until ``self.stop`` is set; then shut down."""
        queryable = session.declare_queryable(
            self.keys.supervisor(self.host), self.requests.on_query
        )
        token = session.liveliness().declare_token(self.keys.alive(f"supervisor.{self.host}"))
        table_pub = bus.publisher(session, self.keys.services(self.host))
        self.watch = TokenWatch(session, self.keys)
        self._update_wanted()
        try:
            self.start_all()
            if on_ready is not None:
                on_ready(self)
            self.session = session
            next_table = time.monotonic()
            while not self.stop.is_set():
                self.requests.serve(timeout=0.1)
                self.poll()
                if time.monotonic() >= next_table:
                    next_table = time.monotonic() + TABLE_PERIOD_S
                    self.publish_table(table_pub)
        finally:
            self.shutdown()
            self.watch.undeclare()
            token.undeclare()
            queryable.undeclare()

    def publish_table(self, pub) -> None:
        """Put this host's table (a ``list`` reply) for the dashboard; a failure is logged."""
        try:
            bus.put(pub, fit(SupervisorReply(ok=True, services=self.table(), host=self.host)))
        except Exception as exc:  # the router is away: the next period tries again
            log.debug("service table not published: %s", clip(exc))

    def _required(self, robot: str) -> list[str]:
        """The behaviour names ``robot``'s arbiter requires."""
        return [
            n
            for s in self.slots.values()
            if s.spec.kind == "arbiter" and s.spec.robot == robot
            for n in arbiter_required(s.spec)
        ]

    def _slot(self, name: str) -> Slot:
        slot = self.slots.get(name)
        if slot is None:
            raise KeyError(clip(f"no service named {name!r}; have {', '.join(self.slots)}"))
        return slot


def _robot_order(robot: str):
    return (len(robot), robot)


def _show(params: dict[str, str]) -> str:
    return clip(" ".join(f"{k}={v}" for k, v in sorted(params.items())))


def _set_if_desire(sample: zenoh.Sample, event: threading.Event) -> None:
    try:
        decode(sample.payload.to_bytes(), Desire)
    except DecodeError:
        return
    event.set()
