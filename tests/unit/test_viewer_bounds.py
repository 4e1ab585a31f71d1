"""Hostile input never grows the dashboard without bound or breaks its panel: behaviour rows,
robots, held map batches, map points and supervisor rows are all capped, and every name from the
wire is clipped and escaped before it reaches the page."""

from __future__ import annotations

from brooks.viewer import state as st
from brooks.viewer import text
from brooks.viewer.robot import MAX_BEHAVIOURS, MAX_PENDING
from conftest import truth_at

from brooks.messages import (
    ArbiterStatus,
    BehaviourStatus,
    Command,
    MapPoints,
    MapSnapshot,
    ServiceInfo,
    SupervisorReply,
    Truth,
    WorldInfo,
)


def row(name: str, priority: int, **flags) -> BehaviourStatus:
    values = dict(alive=True, answered=True, active=True, suppressed=False) | flags
    return BehaviourStatus(name=name, priority=priority, state="S", **values)


def status(rows, tick: int = 1, winner: str = "", missing=()) -> ArbiterStatus:
    cmd = Command(robot="r0", tick=tick, t=tick * 0.1, v=0.0)
    return ArbiterStatus(
        robot="r0",
        tick=tick,
        t=tick * 0.1,
        winner=winner,
        behaviours=list(rows),
        cmd=cmd,
        missing=list(missing),
    )


def truth(robot: str, tick: int = 1) -> Truth:
    return truth_at(tick, robot)


def world(robots) -> WorldInfo:
    return WorldInfo(name="w", walls=[], points=[], robots=list(robots), dt=0.1, mode="realtime")


def test_a_status_with_a_thousand_behaviours_keeps_the_32_highest_priorities():
    s = st.StackState()
    s.apply("k", truth("r0"))  # the run the status belongs to
    s.apply("k", status([row(f"b{i:04d}", i) for i in range(1000)]))
    b = s.snapshot().robots["r0"].behaviours
    assert len(b) == MAX_BEHAVIOURS == 32
    assert min(v["priority"] for v in b.values()) == 1000 - 32
    assert s.counts["behaviours_dropped"] == 1000 - 32


def test_thousands_of_names_over_time_never_hold_more_than_32_rows():
    s = st.StackState()
    for k in range(3000):  # a new name every tick, as a flood of desires would make the arbiter
        s.apply("k", truth("r0", tick=k))
        s.apply("k", status([row("avoid", 70), row(f"x{k}", 10)], tick=k))
    b = s.snapshot().robots["r0"].behaviours
    assert len(b) == 32 and b["avoid"]["alive"] and b["x2999"]["alive"]
    assert not b["x2998"]["alive"]  # no longer listed: kept as dead until room is needed


def test_long_and_markup_names_are_clipped_and_escaped_in_the_panel():
    s = st.StackState()
    long = "r" * 4000
    rows = [row(long, 70, required=True), row("a|b*c", 60), row("<img src=x>", 50)]
    s.apply("k", truth("r0"))
    s.apply("k", status(rows, winner=long, missing=[long] * 500))
    r = s.snapshot().robots["r0"]
    panel = text.behaviour_text(r)
    assert max(len(line) for line in panel.splitlines()) < 1000
    assert "...(4000 chars)" in panel
    assert "a\\|b\\*c" in panel and "\\<img src=x\\>" in panel
    assert "STOP: required behaviour missing:" in panel and "and 492 more" in panel
    table = [line for line in panel.splitlines() if line.startswith("| ")]
    assert all(line.replace("\\|", "").count("|") == 5 for line in table)  # 4 columns each


def test_robots_are_the_ones_the_world_lists():
    s = st.StackState()
    for i in range(100):  # before the world is known: a few are taken, not a hundred
        s.apply("k", truth(f"r{i}"))
    assert len(s.snapshot().robots) == st.MAX_UNLISTED
    s.apply("k", world(["r0", "r1", "a/b", "x" * 65, "*"]))
    assert set(s.snapshot().robots) == {"r0", "r1"}  # the others are not robots of this world
    s.apply("k", truth("r7"))
    s.apply("k", truth("r1", tick=2))
    snap = s.snapshot()
    assert set(snap.robots) == {"r0", "r1"} and snap.robots["r1"].truth.tick == 2
    assert snap.ignored["unknown robot"] == 100 - st.MAX_UNLISTED + 1


def test_held_map_batches_are_bounded_while_no_snapshot_comes():
    s = st.StackState()
    for seq in range(1, 1001):  # joined late, and the mapper never answers the snapshot query
        s.apply("k", MapPoints(robot="r0", tick=seq, t=0.0, seq=seq, xy=[1.0, 2.0]))
    r = s.robots["r0"]
    assert len(r.pending) == MAX_PENDING and r.pending[-1].seq == 1000
    s.apply("k", MapSnapshot(robot="r0", tick=990, seq=990, xy=[0.0, 0.0], lines=[]))
    r = s.snapshot().robots["r0"]
    assert r.map_seq == 1000 and r.n_points == 2 + 2 * 10 and not r.needs_snapshot


def test_map_points_stop_at_the_budget(monkeypatch):
    monkeypatch.setattr(st, "MAX_MAP_POINTS", 10)
    s = st.StackState()
    for seq in range(20):
        s.apply("k", MapPoints(robot="r0", tick=seq, t=0.0, seq=seq, xy=[1.0, 2.0]))
    r = s.snapshot().robots["r0"]
    assert r.n_points == 20 and r.map_seq == 19 and s.counts["map_full"] == 10
    s.apply("k", MapSnapshot(robot="r0", tick=30, seq=30, xy=[0.5] * 60, lines=[]))
    assert s.snapshot().robots["r0"].n_points == 20


def service(name: str, kind: str, pid: int, state: str, restarts: int = 0) -> ServiceInfo:
    """A supervisor row running implementation ``name``, up for 1 s."""
    return ServiceInfo(
        name=name, kind=kind, impl=name, pid=pid, state=state, restarts=restarts, uptime_s=1.0
    )


def test_supervisor_rows_are_bounded_and_clipped_and_the_panel_names_what_is_not_running():
    s = st.StackState()
    rows = [service(f"{'n' * 3000}{i}", "behaviour", 1, "running") for i in range(1000)]
    s.apply("k", SupervisorReply(ok=True, services=rows))
    snap = s.snapshot()
    assert len(snap.services) == st.MAX_SERVICES
    assert max(len(x.name) for x in snap.services) <= st.NAME_LEN
    assert text.health_text(snap) == f"**services**: all {st.MAX_SERVICES} running"
    table = [
        service(*row)
        for row in (
            ("sim", "sim", 10, "running", 0),
            ("avoid", "behaviour", 11, "stalled", 0),
            ("follow", "behaviour", 12, "silent", 0),
            ("mapper", "mapper", 0, "backoff", 2),
            ("wander", "behaviour", 0, "stopped", 0),
        )
    ]
    s.apply("k", SupervisorReply(ok=True, services=table))
    health = text.health_text(s.snapshot())
    assert health.startswith(
        "**services not running**: avoid (stalled), follow (silent), mapper (backoff), "
        "wander (stopped) · 1 running"
    )
    assert "restarted: mapper x2" in health
    s.no_supervisor()
    assert text.health_text(s.snapshot()) == "**services**: no supervisor answered"
