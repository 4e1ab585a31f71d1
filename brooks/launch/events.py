"""Firing a scenario's events during ``brooks run``, and what they excuse.

**When an event fires.** The recorder numbers every published tick with a run-wide step
(brooks/launch/recorder.py). An event for step k fires once the recorder has seen step k.
In lock-step the driver then pauses the simulator, which stops at some step p >= k (the tick it
has published when the pause reaches it: the simulator keeps stepping while the request travels,
so p - k, the *lag*, is a few ticks and not the same every run; each event's ``fired`` step says
what it was). While paused the tick p is answered by the old set of services; the driver does the
work (kill, start, ... waiting until the service's liveliness token is gone or up), resumes, and
the new set answers from step p + 1. A ``swap`` resumes as soon as the new behaviour's token is
up, since the supervisor waits for its first desire, and is done when the old one has stopped. In
real time nothing is paused: the world runs on during the work, as it would for a real robot.

**What is excused.** Each event records ``fired`` and ``done`` (the newest step when its work ended
and the simulator ran again). Late, uncommanded and missing-required ticks in ``[tick, done +
SETTLE_TICKS]`` are no fault (``excuses``, read by metrics.status_faults); nor are the effects of a
service the scenario stopped, until it is started again. The fault ops (sigstop, ...) excuse
nothing. ``TableWatch`` (brooks/launch/tablewatch.py) judges the supervisor's table against what the
events asked for.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from dataclasses import dataclass

from brooks import bus
from brooks.launch.metrics import Excuses
from brooks.launch.ready import sim_control
from brooks.launch.scenario import Event
from brooks.launch.tablewatch import TableWatch
from brooks.messages import SupervisorReply, SupervisorRequest
from brooks.messages.admin import best_reply

log = logging.getLogger("brooks.run")

SETTLE_TICKS = 2
"""Ticks after an event's work is done in which its effects are still no fault."""
TOKEN_TIMEOUT_S = 30.0
"""s to wait for a started service's liveliness token (or a killed one's to go)."""
REQUEST_TIMEOUT_S = 60.0
"""s to wait for the supervisor's answer (a swap waits up to 20 s for the new behaviour)."""
SIGNALS = {"sigstop": signal.SIGSTOP, "sigcont": signal.SIGCONT, "sigkill": signal.SIGKILL}


@dataclass
class Fired:
    """What became of one event: the steps it fired at and finished by, and the outcome."""

    event: Event
    fired: int = -1  # run step the simulator stood at when the work began (-1: never fired)
    done: int = -1  # newest run step when the work ended and the simulator ran again
    ok: bool = False
    message: str = ""

    def row(self) -> dict:
        """The event's row of ``metrics.json`` ``events`` (without its window counts)."""
        e = self.event
        return {
            "tick": e.tick,
            "op": e.op,
            "name": e.name,
            "impl": e.impl,
            "fired": self.fired,
            "done": self.done,
            "lag": self.fired - e.tick if self.fired >= 0 else None,
            "ok": self.ok,
            "message": self.message,
        }


def token_name(service: str, kind: str) -> str:
    """The ``<ns>/alive/<process>`` token a service's process holds: sim, viewer, or
    ``<base>.<robot>`` (service ``follow`` -> ``follow.r0``, ``follow.r1`` -> ``follow.r1``)."""
    if kind in ("sim", "viewer"):
        return kind
    base, dot, robot = service.rpartition(".")
    if dot and robot.startswith("r") and robot[1:].isdigit():
        return service
    return f"{service}.r0"


def swapped_in(name: str, impl: str) -> str:
    """The service a swap starts: named after ``impl``, on ``name``'s robot."""
    _, dot, robot = name.rpartition(".")
    scoped = dot and robot.startswith("r") and robot[1:].isdigit()
    return f"{impl}.{robot}" if scoped else impl


class EventDriver:
    """Fires the scenario's events in order on the experiment thread (``run``)."""

    def __init__(self, session, keys, sup, rec, watch: TableWatch, lockstep: bool, stop):
        self.session, self.keys, self.sup, self.rec = session, keys, sup, rec
        self.watch, self.lockstep, self.stop = watch, lockstep, stop
        self.fired: list[Fired] = []
        self.busy = False  # doing an event's work (the idle check waits)
        self.stopped_by_signal: set[int] = set()  # pids the fault ops stopped (SIGCONT at end)

    def run(self, events: tuple[Event, ...], progress) -> None:
        """Fire ``events`` as the run reaches them; ``progress()`` is called while waiting and
        returns False to give up (idle run, stop asked)."""
        groups: dict[int, list[Event]] = {}
        for e in events:
            groups.setdefault(e.tick, []).append(e)
        for tick, group in sorted(groups.items()):
            reached = self.rec.watch(tick)
            while not reached.wait(0.1):
                if self.rec.done.is_set() or not progress():
                    self.fired += [Fired(e, message="not reached") for e in group]
                    return
            self.busy = True
            try:
                self.fire(group)
            finally:
                self.busy = False

    def fire(self, group: list[Event]) -> None:
        """Pause (lock-step), do each event's work, resume; one Fired per event."""
        paused = self.lockstep and self._pause()
        fired = self._quiet_step() if paused else self.rec.step
        for event in group:
            f = Fired(event, fired=fired)
            self.fired.append(f)
            names = {event.name, swapped_in(event.name, event.impl) if event.impl else ""} - {""}
            if event.scheduled:
                self.watch.busy |= names
            try:
                f.ok, f.message = self.do(event, paused)
            except Exception as exc:  # an event that cannot be done is a failed event
                log.exception("event %s failed", event.label())
                f.ok, f.message = False, f"error: {exc}"
            finally:
                self.watch.busy -= names
        if paused:
            self._resume()
        done = self.rec.step
        for f in self.fired[-len(group) :]:
            f.done = max(done, f.fired)
            level = logging.INFO if f.ok else logging.WARNING
            log.log(
                level, "event %s: %s (steps %d..%d)", f.event.label(), f.message, f.fired, f.done
            )

    # the work of one event ------------------------------------------------------------------
    def do(self, e: Event, paused: bool) -> tuple[bool, str]:
        """The work of one event (the simulator is ``paused`` or not): (ok, message)."""
        if e.op in SIGNALS:
            return self._signal(e)
        if e.op == "reset":
            reply = sim_control(self.session, self.keys, "reset")
            return (reply is not None and reply.ok), _text(reply)
        if e.op == "pause":
            if not paused:
                sim_control(self.session, self.keys, "pause")
            self.stop.wait(e.seconds)
            if not paused:
                self._resume()
            return True, f"paused {e.seconds:g} s"
        kind = self.watch.kinds.get(e.name, "behaviour")
        if e.op == "swap":
            return self._swap(e, kind, paused)
        reply = self._ask(SupervisorRequest(op=e.op, name=e.name))
        if not reply.ok:
            return False, reply.message
        token = token_name(e.name, self.watch.kinds.get(e.name, kind))
        if e.op == "kill":
            self.watch.expect(e.name, "stopped")
            gone = self._wait_token(token, present=False)
            return gone, reply.message + ("" if gone else f"; its token {token} stayed")
        self.watch.expect(e.name, "running", kind)
        up = self._wait_token(token, present=True)
        return up, reply.message + ("" if up else f"; no token {token} within the time")

    def _swap(self, e: Event, kind: str, paused: bool) -> tuple[bool, str]:
        new = swapped_in(e.name, e.impl)
        result: list = []
        worker = threading.Thread(
            target=lambda: result.append(
                self._ask(SupervisorRequest(op="swap", name=e.name, impl=e.impl))
            ),
            daemon=True,
        )
        worker.start()
        if paused:  # the supervisor waits for the new one's first desire: ticks must run
            self._wait_token(token_name(new, kind), present=True, alive=worker)
            self._resume()
        worker.join(REQUEST_TIMEOUT_S + 5.0)
        reply = result[0] if result else None
        if reply is None or not reply.ok:
            return False, reply.message if reply else "no answer from the supervisor"
        self.watch.expect(e.name, None)
        self.watch.expect(new, "running", kind)
        return True, reply.message

    def _ask(self, req: SupervisorRequest) -> SupervisorReply:
        """One request to ``<ns>/supervisor/*``, as ``brooks kill|start|...`` sends it: the work is
        done on the supervisor's own thread, so the processes it starts are its children for
        good (a child gets SIGTERM when the thread that started it ends: PR_SET_PDEATHSIG)."""
        replies = bus.request(
            self.session, self.keys.supervisor(), req, SupervisorReply, REQUEST_TIMEOUT_S
        )
        return best_reply(replies) or SupervisorReply(ok=False, message="no answer")

    def _signal(self, e: Event) -> tuple[bool, str]:
        rows = {r.name: r for r in self.sup.table()}
        row = rows.get(e.name)
        if row is None or not row.pid:
            return False, f"no running service {e.name!r}"
        os.kill(row.pid, SIGNALS[e.op])
        if e.op == "sigstop":
            self.stopped_by_signal.add(row.pid)
        elif e.op == "sigcont":
            self.stopped_by_signal.discard(row.pid)
        return True, f"{e.op.upper()} sent to {e.name} (pid {row.pid})"

    def release(self) -> None:
        """SIGCONT every process a sigstop event left stopped (so it can shut down)."""
        for pid in self.stopped_by_signal:
            try:
                os.kill(pid, signal.SIGCONT)
            except OSError:
                pass
        self.stopped_by_signal.clear()

    # the simulator and tokens ---------------------------------------------------------------
    def _pause(self) -> bool:
        for _ in range(3):
            reply = sim_control(self.session, self.keys, "pause", timeout=2.0)
            if reply is not None and reply.ok:
                return True
        log.warning("the simulator did not pause; firing while it runs")
        return False

    def _quiet_step(self, quiet: float = 0.05) -> int:
        """The newest step once none has arrived for ``quiet`` s (the paused tick is in)."""
        step, since = self.rec.step, time.monotonic()
        while time.monotonic() - since < quiet:
            time.sleep(0.005)
            if self.rec.step != step:
                step, since = self.rec.step, time.monotonic()
        return step

    def _resume(self) -> None:
        """Resume the simulator; a restarted one may take a moment to serve control."""
        deadline = time.monotonic() + TOKEN_TIMEOUT_S
        while time.monotonic() < deadline and not self.stop.is_set():
            reply = sim_control(self.session, self.keys, "resume", timeout=2.0)
            if reply is not None and reply.ok:
                return
            time.sleep(0.1)
        log.warning("the simulator did not accept resume")

    def _wait_token(self, token: str, present: bool, alive=None) -> bool:
        """Until ``<ns>/alive/<token>`` is up (``present``) or gone; False on timeout."""
        deadline = time.monotonic() + TOKEN_TIMEOUT_S
        while time.monotonic() < deadline and not self.stop.is_set():
            names = bus.alive_names(self.session, self.keys.alive_all(), timeout=1.0)
            if (token in names) == present:
                return True
            if alive is not None and not alive.is_alive():
                return False
            time.sleep(0.02)
        return False


def _text(reply) -> str:
    return "no answer" if reply is None else reply.message


def excuses(fired: list[Fired], ticks: int) -> Excuses:
    """What the fired events excuse: ``[tick, done + SETTLE_TICKS]`` of each scheduled event,
    and a service's absence from its scheduled kill (or swap) until it is started again (to
    ``done + SETTLE_TICKS`` of that start) or the run's end."""
    out = Excuses()
    down_since: dict[str, int] = {}
    for f in fired:
        e = f.event
        if not e.scheduled or f.fired < 0:
            continue
        out.windows.append((e.tick, f.done + SETTLE_TICKS))
        if e.op == "kill":
            down_since.setdefault(e.name, f.fired)
        elif e.op in ("start", "restart") and e.name in down_since:
            out.down.setdefault(e.name, []).append((down_since.pop(e.name), f.done + SETTLE_TICKS))
        elif e.op == "swap":
            down_since.setdefault(e.name, f.fired)
    for name, since in down_since.items():
        out.down.setdefault(name, []).append((since, ticks))
    return out
