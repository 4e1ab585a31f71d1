"""The supervisors' tables in the dashboard's state: every host's rows merged, a silent host's
table dropped after the staleness age, hosts and rows bounded."""

from __future__ import annotations

from brooks.viewer import state as st
from brooks.viewer import text

from brooks.messages import ServiceInfo, SupervisorReply


def table(host: str, *names: str, state: str = "running") -> SupervisorReply:
    """A supervisor's table of behaviours ``names``."""
    rows = [ServiceInfo(n, "behaviour", n, 1, state, 0, 1.0, host) for n in names]
    return SupervisorReply(ok=True, services=rows, host=host)


def test_hosts_tables_merge_and_a_silent_hosts_table_expires():
    now = [0.0]
    s = st.StackState(clock=lambda: now[0])
    s.apply("ns/services/b", table("b", "wander"))
    s.apply("ns/services/a", table("a", "avoid", "follow"))
    snap = s.snapshot()
    assert [(x.host, x.name) for x in snap.services] == [
        ("a", "avoid"),
        ("a", "follow"),
        ("b", "wander"),
    ]
    assert text.health_text(snap) == "**services**: all 3 running"
    now[0] = 2.0
    s.apply("ns/services/a", table("a", "avoid", state="stalled"))  # a's newer table
    s.expire_services(3.0)
    assert [x.name for x in s.snapshot().services] == ["avoid", "wander"]
    now[0] = 3.5  # b last put at 0.0: gone; a put at 2.0: kept
    s.expire_services(3.0)
    assert [(x.host, x.state) for x in s.snapshot().services] == [("a", "stalled")]
    now[0] = 9.0
    s.expire_services(3.0)
    assert s.snapshot().services is None and s.counts["stale_table"] == 2
    assert text.health_text(s.snapshot()) == "**services**: no supervisor answered"


def test_refusals_and_floods_of_hosts_are_bounded():
    s = st.StackState(clock=lambda: 0.0)
    s.apply("ns/services/a", SupervisorReply(ok=False, message="no"))
    assert s.snapshot().services is None
    for i in range(st.MAX_HOSTS + 5):
        s.apply(f"ns/services/h{i:03d}", table(f"h{i}", *(f"b{k}" for k in range(10))))
    assert len(s.tables) == st.MAX_HOSTS and s.counts["too_many_hosts"] == 5
    assert len(s.snapshot().services) == st.MAX_SERVICES
