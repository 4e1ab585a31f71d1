"""Behaviours' reports (``Desire.report``): the codec, its refusals, follow's and avoid's values,
the runner's passing them on and the arbiter's status rows carrying them."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from brooks.services.arbiter.service import Arbiter
from brooks.services.behaviours.avoid import Avoid
from brooks.services.behaviours.cruise import Cruise
from brooks.services.behaviours.follow import Follow
from brooks.services.behaviours.runner import BehaviourNode
from conftest import odom_at
from test_behaviours import make, obs, with_range

from brooks import edges
from brooks.behaviour import Wish, metrics
from brooks.codec import DecodeError, decode, encode
from brooks.messages import BehaviourStatus, Channel, Desire, Metric, Sonar
from brooks.robots import PEOPLEBOT


def desire(report, tick=3, **kw) -> Desire:
    return Desire("r0", "follow", tick, tick * 0.1, 60, "FOLLOW", report=report, **kw)


def test_report_round_trips_and_old_messages_decode_without_one():
    d = desire([Metric("error_m", -0.0412), Metric("turn_rad", 0.5)], vel=Channel(0.15))
    back = decode(encode(d))
    assert back == d and back.report[0] == Metric("error_m", -0.0412)
    plain = msgpack.unpackb(encode(desire([])), raw=False)
    del plain["report"]  # a message from before the field
    assert decode(msgpack.packb(plain)).report == []
    row = msgpack.unpackb(encode(BehaviourStatus("a", 1, "S", True, True, True, False)))
    del row["report"]
    row["type"] = "BehaviourStatus"
    assert decode(msgpack.packb(row)).report == []


def forged(report_field) -> bytes:
    """A Desire's bytes with ``report`` replaced by whatever a forger sends."""
    plain = msgpack.unpackb(encode(desire([])), raw=False)
    plain["report"] = report_field
    return msgpack.packb(plain)


@pytest.mark.parametrize(
    "report, why",
    [
        ([{"name": f"m{i}", "value": 1.0} for i in range(9)], "at most 8"),
        ([{"name": "a", "value": 1.0}, {"name": "a", "value": 2.0}], "twice"),
        ([{"name": "x" * 33, "value": 1.0}], "at most 32"),
        ([{"name": "", "value": 1.0}], "expected"),
        ([{"name": "Error_m", "value": 1.0}], "expected"),
        ([{"name": "error m", "value": 1.0}], "expected"),
        ([{"name": "e", "value": float("nan")}], "not finite"),
        ([{"name": "e", "value": float("inf")}], "not finite"),
        ([{"name": "e", "value": "0.1"}], "expected a number"),
        ([{"name": "e", "value": True}], "expected a number"),
        ([{"name": "e"}], "value"),
        ([{"name": "e", "value": 1.0, "unit": "m"}], "unknown field"),
        ({"e": 1.0}, "expected a list"),
    ],
)
def test_a_bad_report_is_refused_on_decode_and_construction(report, why):
    with pytest.raises(DecodeError, match=why):
        decode(forged(report), Desire)
    if isinstance(report, list) and all(set(r) == {"name", "value"} for r in report):
        with pytest.raises(DecodeError, match=why):
            desire([Metric(**r) for r in report])


def test_metrics_take_a_dict_in_name_order():
    out = metrics({"nearest_m": np.float32(0.25), "a_rad": 1})
    assert out == [Metric("a_rad", 1.0), Metric("nearest_m", 0.25)]
    assert type(out[1].value) is float
    assert metrics({}) == []
    for bad in ({"e": math.nan}, {"E": 1.0}, {1: 1.0}, {"e": True}, [("e", 1.0)], None):
        with pytest.raises(DecodeError):
            metrics(bad)
    with pytest.raises(DecodeError, match="at most 8"):
        metrics({f"m{i}": 1.0 for i in range(9)})


# follow and avoid --------------------------------------------------------------------------
def test_follow_reports_the_error_its_pid_steers_on():
    f = make(Follow)
    o = obs(with_range(0, 0.62))  # the left +90 deg transducer sees a wall 0.62 m off the body
    wish = f.update(o)
    assert wish is not None and f.state == "FOLLOW"
    near = edges.nearest_edge(o, f.radius)
    assert f.report == {"error_m": pytest.approx(edges.follow_error(near))}
    assert f.report["error_m"] == pytest.approx(0.12, abs=2e-3)  # too far: + (0.62 - 0.5)
    f.update(obs(with_range(0, 0.41)))
    assert f.report["error_m"] == pytest.approx(-0.09, abs=2e-3)  # too close: -
    f.report = {}
    assert f.update(obs()) is None and f.report == {}  # IDLE: nothing to report


def test_follow_reports_the_smoothed_distance_when_smoothing():
    f = make(Follow, smooth=2)
    f.update(obs(with_range(0, 0.6)))
    f.update(obs(with_range(0, 0.4)))
    assert f.report["error_m"] == pytest.approx(0.0, abs=2e-3)  # mean of 0.6 and 0.4, minus 0.5


def test_avoid_reports_its_nearest_watched_echo_turning_or_not():
    a = make(Avoid)
    o = obs(with_range(3, 0.8))  # a front transducer, far: no turn
    assert a.update(o) is None and a.state == "IDLE"
    assert a.report["nearest_m"] == pytest.approx(0.8, abs=1e-6)
    r = with_range(3, 0.8)
    r[4] = with_range(4, 0.15)[4]  # another front one, close: turn
    o = obs(r)
    assert a.update(o) is not None and a.state != "IDLE"
    assert a.report["nearest_m"] == pytest.approx(float(o.clearances(a.radius).min()))
    assert a.report["nearest_m"] == pytest.approx(0.15, abs=1e-6)
    rear = with_range(11, 0.1)  # a rear transducer avoid does not watch
    assert a.update(obs(rear)) is None and a.report == {}
    assert a.update(obs()) is None and a.report == {}  # no echo at all: a gap, not a number


# the runner --------------------------------------------------------------------------------
class Pub:
    def __init__(self):
        self.sent = []

    def put(self, data):
        self.sent.append(decode(data, Desire))


class Odd(Cruise):
    """Reports ``k`` on odd ticks only; on tick 4 a bad report, tick 6 raises."""

    def update(self, obs):
        wish = super().update(obs)
        if obs.tick % 2:
            self.report["k"] = obs.tick
        if obs.tick == 4:
            self.report = {"k": math.inf}
        if obs.tick == 6:
            self.report["k"] = 6.0
            raise RuntimeError("bug")
        return wish


def run(b, ticks):
    node = BehaviourNode(b, "r0")
    pub = Pub()
    node.start(PEOPLEBOT.info("r0"), pub)
    for k in ticks:
        node("k/odom", odom_at(k))
        node("k/sonar", Sonar("r0", k, k * 0.1, [5.0] * 16, 5.0))
    return node, pub.sent


def test_runner_sends_each_ticks_report_alone_and_refuses_a_bad_one():
    node, sent = run(Odd(), range(1, 8))
    assert [d.tick for d in sent] == list(range(1, 8))
    assert [d.report for d in sent] == [
        [Metric("k", 1.0)],
        [],  # not set this tick: not sent (the runner empties it)
        [Metric("k", 3.0)],
        [],  # refused (inf): counted, the wish still goes
        [Metric("k", 5.0)],
        [],  # update raised: no opinion, no report
        [Metric("k", 7.0)],
    ]
    assert sent[3].vel is not None and sent[5].vel is None
    assert node.bad_reports == 1 and node.failures == 1


def test_runner_sends_avoids_report_with_its_no_opinion():
    node, sent = run(Avoid(), [1])
    (d,) = sent
    assert not d.has_opinion and d.report == []  # 5 m everywhere: no echo, nothing to report
    a = Avoid()
    a.setup(PEOPLEBOT.info("r0"))
    a.initialise()
    wish = a.update(obs(with_range(3, 0.8)))
    assert wish is None and a.report
    assert Wish(vel=0.1).to_desire("r0", "x", 1, 0.1, 1, "S", 0, metrics(a.report)).report


# the arbiter -------------------------------------------------------------------------------
def test_status_rows_carry_the_answered_desires_reports():
    arb = Arbiter("r0", deadline=1.0)
    arb.on_sonar(5, 0.5, now=0.0)
    arb.on_desire("follow", desire([Metric("error_m", 0.07)], tick=5, vel=Channel(0.15)))
    arb.on_desire("follow", desire([Metric("error_m", 0.08)]))  # tick 3: no tick of its own
    [verdict] = arb.due(1.0, {"follow", "avoid"})  # avoid never answered: past the deadline
    rows = {b.name: b for b in verdict.status().behaviours}
    assert rows["follow"].report == [Metric("error_m", 0.07)]
    assert rows["avoid"].report == [] and not rows["avoid"].answered
    assert verdict.cmd.v == 0.15
