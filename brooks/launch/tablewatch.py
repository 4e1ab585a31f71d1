"""Watching the supervisor's table during ``brooks run``: the faults it shows.

``TableWatch`` compares the table with what the scenario's events asked for, every ``POLL_S``
s: a restart, or a state other than expected (exited, backoff, stalled, silent, a stopped
service the scenario did not stop, a row gone), is a fault at the newest run step seen. The
event driver (brooks/launch/events.py) says what it now expects (``expect``) and which services
an event is working on (``busy``: not judged meanwhile).
"""

from __future__ import annotations

import threading

POLL_S = 0.1
"""s between two looks at the supervisor's table."""
RESTARTED = "was restarted by the supervisor"


class TableWatch:
    """Faults seen in the supervisor's table; ``expect`` and ``busy`` are set by the driver."""

    def __init__(self, sup, rec):
        self.sup, self.rec = sup, rec
        rows = sup.table()
        self.expected = {r.name: "running" for r in rows}
        self.kinds = {r.name: r.kind for r in rows}
        self.restarts = {r.name: r.restarts for r in rows}
        self.busy: set[str] = set()
        self.faults: dict[tuple[str, str], list] = {}  # (service, what) -> [first, count, last]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True, name="table-watch")

    def start(self) -> TableWatch:
        """Start looking at the table every ``POLL_S`` s on a thread of its own."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the looking thread (waits up to 5 s for it)."""
        self._stop.set()
        self._thread.join(5.0)

    def _loop(self) -> None:
        while not self._stop.wait(POLL_S):
            self.poll()

    def fault(self, service: str, what: str, step: int, count: int = 1) -> None:
        """Note a fault seen at ``step``; ``count``: restarts (for the others: polls)."""
        entry = self.faults.setdefault((service, what), [step, 0, step])
        entry[1] += count
        entry[2] = step

    def expect(self, service: str, state: str | None, kind: str = "") -> None:
        """The state the scenario now wants for ``service`` (None: it left the table)."""
        with self._lock:
            if state is None:
                self.expected.pop(service, None)
            else:
                self.expected[service] = state
                self.kinds.setdefault(service, kind)
            self.restarts.pop(service, None)  # re-read at the next poll

    def poll(self) -> None:
        """One look at the supervisor's table: note every restart and unexpected state."""
        rows = self.sup.table()
        step = max(self.rec.step, 0)
        with self._lock:
            present = set()
            for row in rows:
                present.add(row.name)
                self.kinds.setdefault(row.name, row.kind)
                if row.name in self.busy:
                    self.restarts[row.name] = row.restarts
                    continue
                want = self.expected.setdefault(row.name, "running")
                base = self.restarts.setdefault(row.name, row.restarts)
                if row.restarts > base:
                    self.fault(row.name, RESTARTED, step, row.restarts - base)
                    self.restarts[row.name] = row.restarts
                if row.state != want:
                    self.fault(row.name, _state_text(row.state, want), step)
            for name, want in self.expected.items():
                if want == "running" and name not in present and name not in self.busy:
                    self.fault(name, "left the service table, not by the scenario", step)

    def restarts_seen(self) -> int:
        """Restarts the scenario did not ask for."""
        return sum(n for (_, what), (_, n, _) in self.faults.items() if what == RESTARTED)

    def lines(self) -> list[tuple[int, str, str]]:
        """(first step, service, what) of every fault: with the number of restarts, or the
        ticks over which a state was seen."""
        out = []
        for (service, what), (first, count, last) in self.faults.items():
            if what == RESTARTED:
                more = f" ({count} times)" if count > 1 else ""
            else:
                more = f" (seen to tick {last})" if last > first else ""
            out.append((first, service, what + more))
        return sorted(out)


def _state_text(state: str, want: str) -> str:
    texts = {
        "stalled": "stalled (its process is stopped by a signal)",
        "silent": "went silent (its liveliness token is gone while the process runs)",
        "exited": "died (its process exited)",
        "backoff": "died (the supervisor is waiting to restart it)",
        "failed": "failed (the supervisor gave up restarting it)",
    }
    if state == "stopped" and want == "running":
        return "was stopped, not by the scenario"
    if state == "running" and want == "stopped":
        return "is running although the scenario stopped it"
    return texts.get(state, f"is {state} (expected {want})")
