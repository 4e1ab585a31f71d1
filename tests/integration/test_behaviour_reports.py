"""Behaviours' reports on the wire, end to end: follow's ``error_m`` and avoid's ``nearest_m``
go from the runner processes through the arbiter's status rows to the dashboard's plots.

A lock-step stack of real processes (sim, cruise, follow, avoid, arbiter) on a real router; the
dashboard's feed (``ViewerNode`` into a ``StackState``) runs in the test, beside a subscriber that
hears every desire and status itself. The robot starts 1.16 m (from its body) short of the
arena's central box, heading at it: follow has no edge within its 1 m for the first ticks, so the
plot must begin with a gap, then carry exactly the numbers follow and avoid put on the wire.
"""

from __future__ import annotations

import math
import threading

import pytest
from brooks.viewer.feed import ViewerNode
from brooks.viewer.state import REPORT_AGE, StackState

from brooks import bus
from brooks.messages import ArbiterStatus, Desire, Reply, SimControl
from brooks.messages.control import report_dict
from tests.conftest import wait_for

TICKS = 120
"""Ticks run (12 s of sim time at 0.1 s): the sim pauses once tick TICKS is published."""


@pytest.mark.timeout(120)
def test_reports_reach_the_arbiters_rows_and_the_dashboards_plots(router, services, client):
    keys = router.keys
    heard = bus.Inbox((Desire, ArbiterStatus), name="test")
    subs = [
        client.declare_subscriber(keys.desires("r0"), heard),
        client.declare_subscriber(keys.arbiter_status("r0"), heard),
    ]
    state = StackState()
    feed = ViewerNode(client, keys, state, retry=0.2)
    stop = threading.Event()
    worker = threading.Thread(target=feed.run, args=(stop,), daemon=True)
    worker.start()
    services.start(
        "sim", "sim", "--map", "arena", "--mode", "lockstep", "--seed", "4",
        "--start", "3.0,3.0,0.0", "--pause-at", str(TICKS), "--lockstep-timeout", "30",
    )  # fmt: skip
    for name in ("cruise", "follow", "avoid"):
        services.start(name, "behaviour", name)
    services.start("arbiter", "arbiter", "--require", "avoid", "--deadline", "30")  # load-proof

    def ready():
        live = bus.alive_names(client, keys.alive_behaviours("r0"))
        return {"cruise", "follow", "avoid"} <= live and bus.alive_names(
            client, keys.alive_controllers("r0")
        )

    wait_for(ready, timeout=60, what="three behaviours and the arbiter live")
    [reply] = bus.request(client, keys.sim_control(), SimControl(op="resume"), Reply)
    assert reply.ok, reply
    msgs: list = []
    try:

        def done():
            msgs.extend(m for _k, m in heard.drain())
            r = state.snapshot().robots.get("r0")
            return (
                r is not None
                and r.truth is not None
                and r.truth.tick == TICKS
                and any(isinstance(m, ArbiterStatus) and m.tick == TICKS for m in msgs)
                and r
            )

        r = wait_for(done, timeout=60, what=f"tick {TICKS} in the dashboard's state")
    finally:
        stop.set()
        worker.join(5)
        feed.close()
        for sub in subs:
            sub.undeclare()
    desires = {(m.name, m.tick): m for m in msgs if isinstance(m, Desire)}
    statuses = {m.tick: m for m in msgs if isinstance(m, ArbiterStatus)}
    assert len(statuses) == TICKS + 1 and heard.rejected == 0

    # the arbiter's row of each behaviour carries exactly the report of its desire for that tick
    for tick, status in statuses.items():
        for row in status.behaviours:
            d = desires.get((row.name, tick))
            assert row.answered and d is not None, (tick, row)
            assert row.report == d.report, (tick, row.name)

    follow = [(d.t, report_dict(d.report)["error_m"]) for (n, _k), d in desires.items()
              if n == "follow" and d.report]  # fmt: skip
    avoid = [(d.t, report_dict(d.report)["nearest_m"]) for (n, _k), d in desires.items()
             if n == "avoid" and d.report]  # fmt: skip
    assert all(not desires[("cruise", k)].report for k in range(TICKS + 1))  # reports nothing
    first_follow = min(t for t, _v in follow)
    assert first_follow >= 0.3  # no edge within 1 m at the start: follow reported nothing
    assert len(follow) >= TICKS // 2 and len(avoid) >= TICKS // 2

    # the dashboard's plots: each value is one that behaviour put on the wire at most
    # REPORT_AGE before the sample, a gap (NaN) before follow first reported
    rows = list(r.plot)
    assert len(rows) >= TICKS // 3
    for t, err, near, _clear in rows:
        for value, reported in ((err, follow), (near, avoid)):
            if math.isfinite(value):
                assert any(
                    v == value and t - REPORT_AGE - 1e-9 <= tk <= t + 1e-9 for tk, v in reported
                ), (t, value)
        if t < first_follow:
            assert math.isnan(err), (t, err)
    assert any(math.isnan(e) for _t, e, _n, _c in rows)
    assert sum(math.isfinite(e) for _t, e, _n, _c in rows) >= len(rows) // 2
    assert sum(math.isfinite(n) for _t, _e, n, _c in rows) >= len(rows) // 2
