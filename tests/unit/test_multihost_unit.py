"""Parts of a stack spread over hosts: which rows ``brooks up --services`` picks
(``select_services``), and ``brooks ps|kill`` hearing every host's supervisor on
``<ns>/supervisor/*`` (each replies on the query's key, so replies must not be consolidated).
"""

from __future__ import annotations

import uuid

import pytest

from brooks import bus
from brooks.codec import encode
from brooks.launch.ctl import call
from brooks.launch.table import StackOptions, build_table
from brooks.launch.up import select_services
from brooks.messages import ServiceInfo, SupervisorReply, SupervisorRequest
from brooks.procs import free_port

STACK = build_table(StackOptions(mode="lockstep", seed=7, map="arena"))


def names(rows) -> list[str]:
    """The rows' service names, in table order."""
    return [s.name for s in rows]


def test_no_services_means_every_row():
    assert names(select_services(STACK, ())) == names(STACK)


def test_kinds_pick_their_rows_and_behaviour_is_behaviours():
    assert names(select_services(STACK, ("mapper", "viewer"))) == ["mapper", "viewer"]
    assert names(select_services(STACK, ("sim",))) == ["sim"]
    want = ["avoid", "follow", "wander", "arbiter"]
    assert names(select_services(STACK, ("behaviours", "arbiter"))) == want
    assert names(select_services(STACK, ("behaviour", "arbiter"))) == want


def test_a_row_name_picks_that_row_alone():
    assert names(select_services(STACK, ("follow",))) == ["follow"]
    assert names(select_services(STACK, ("follow", "sim"))) == ["sim", "follow"]


def test_an_unknown_word_is_refused_with_the_kinds():
    with pytest.raises(ValueError, match="cruise.*not a kind"):
        select_services(STACK, ("sim", "cruise"))


def test_three_hosts_split_the_table_once():
    """The three-host layout of tests/integration/test_multihost.py runs every row once."""
    parts = [("mapper", "viewer"), ("sim",), ("behaviours", "arbiter")]
    picked = [n for p in parts for n in names(select_services(STACK, p))]
    assert sorted(picked) == sorted(names(STACK))


def row(name: str, host: str) -> ServiceInfo:
    """A running row of ``host``."""
    return ServiceInfo(
        name=name, kind="behaviour", impl=name, pid=1, state="running", restarts=0,
        uptime_s=1.0, host=host,
    )  # fmt: skip


def test_ctl_hears_every_hosts_supervisor():
    """Two supervisors (``a`` with follow, ``b`` with wander) answer on their own keys, each
    replying on the wildcard the request came on: ``ps`` merges both tables, ``kill`` gets
    the owner's answer, whichever host answers first."""
    port, ns = free_port(), f"u{uuid.uuid4().hex[:8]}"
    owned = {"a": "follow", "b": "wander"}

    def queryable(host: str):
        def on_query(query):
            req = bus.read_request(query, SupervisorRequest)
            if req.op == "list":
                reply = SupervisorReply(ok=True, services=[row(owned[host], host)], host=host)
            elif req.name == owned[host]:
                reply = SupervisorReply(ok=True, message=f"{req.name} stopped", host=host)
            else:
                reply = SupervisorReply(ok=False, message="no service", host=host, owner=False)
            query.reply(query.key_expr, encode(reply))

        return on_query

    with bus.open_session(bus.router_bus(port, ns)):
        sessions = [bus.open_session(bus.client_bus(port, ns)) for _ in owned]
        try:
            keys = bus.client_bus(port, ns).keys
            qs = [
                s.declare_queryable(keys.supervisor(h), queryable(h))
                for s, h in zip(sessions, owned, strict=True)
            ]
            cfg = bus.client_bus(port, ns)
            cfg.connect_timeout = 5.0
            listed = call(cfg, SupervisorRequest(op="list"), timeout=3.0)
            assert sorted((s.host, s.name) for s in listed.services) == [
                ("a", "follow"),
                ("b", "wander"),
            ]
            for name, host in (("follow", "a"), ("wander", "b")):
                reply = call(cfg, SupervisorRequest(op="kill", name=name), timeout=3.0)
                assert reply.ok and reply.host == host, reply
            for q in qs:
                q.undeclare()
        finally:
            for s in sessions:
                s.close()
