"""PreemptWatch (the one rule for when a behaviour is told it was pre-empted) and the runner
calling ``Behaviour.preempted``."""

import logging

from brooks.services.behaviours.cruise import Cruise
from brooks.services.behaviours.runner import BehaviourNode
from conftest import odom_at, status_at

from brooks.behaviour import PreemptWatch
from brooks.codec import decode
from brooks.messages import Sonar
from brooks.robots import PEOPLEBOT


def feed(watch, verdicts):
    return [watch.see(winner, active) for winner, active in verdicts]


def test_preempted_once_when_a_higher_priority_takes_over_an_active_behaviour():
    w = PreemptWatch("wander")
    got = feed(w, [("wander", True), ("wander", True), ("avoid", True), ("avoid", True)])
    assert got == [None, None, "avoid", None]


def test_yielding_is_not_preemption():
    w = PreemptWatch("follow")
    assert feed(w, [("follow", True), ("wander", False), ("wander", True)]) == [None, None, None]


def test_never_in_control_is_never_preempted():
    w = PreemptWatch("wander")
    assert feed(w, [("avoid", True), ("follow", True), ("", True)]) == [None, None, None]


def test_no_winner_ends_the_spell_without_a_hook():
    w = PreemptWatch("wander")
    assert feed(w, [("wander", True), ("", True), ("avoid", True)]) == [None, None, None]


def test_each_spell_of_control_can_be_preempted_once():
    w = PreemptWatch("wander")
    got = feed(
        w,
        [("wander", True), ("avoid", True), ("wander", True), ("follow", True), ("avoid", True)],
    )
    assert got == [None, "avoid", None, "follow", None]


def test_reset_forgets_the_spell():
    w = PreemptWatch("wander")
    w.see("wander", True)
    w.reset()
    assert w.see("avoid", True) is None


# The runner (BehaviourNode, no Zenoh) telling its behaviour, fed messages by hand.

E1, E2 = 7, 8


class Recording(Cruise):
    """Cruise that records its lifecycle calls; ``fail`` makes ``preempted`` raise."""

    def __init__(self, fail=False, **kw):
        super().__init__(**kw)
        self.calls, self.fail = [], fail

    def initialise(self):
        super().initialise()
        self.calls.append("initialise")

    def update(self, obs):
        self.calls.append(f"update {obs.tick}")
        return super().update(obs)

    def preempted(self, by):
        self.calls.append(f"preempted {by}")
        if self.fail:
            raise RuntimeError("boom")


class Pub:
    def __init__(self):
        self.sent = []

    def put(self, data):
        self.sent.append(decode(data))


def runner(fail=False):
    b = Recording(fail=fail)
    n = BehaviourNode(b, "r0")
    n.rejected = []
    n.reject = lambda key, why: n.rejected.append(why)
    n.start(PEOPLEBOT.info("r0"), Pub())
    return n, b


def sonar(tick, epoch=E1):
    return Sonar(robot="r0", tick=tick, t=tick * 0.1, ranges=[5.0] * 16, max_range=5.0, epoch=epoch)


def tick(n, k, winner, epoch=E1, active=True):
    """Tick ``k``: odom and sonar, then the arbiter's verdict with ``winner``."""
    n("k/odom", odom_at(k, "r0", epoch))
    n("k/sonar", sonar(k, epoch))
    status = status_at(k, [("cruise", 10), ("avoid", 70)], epoch=epoch, winner=winner)
    status.behaviours[0].active = active
    n("k/arbiter/status", status)


def test_runner_calls_preempted_before_the_next_update_and_logs_it(caplog):
    n, b = runner()
    with caplog.at_level(logging.INFO, logger="brooks.behaviour"):
        tick(n, 1, "cruise")
        tick(n, 2, "avoid")
        tick(n, 3, "avoid")
    assert b.calls == ["initialise", "update 1", "update 2", "preempted avoid", "update 3"]
    assert n.preemptions == 1
    assert "cruise: pre-empted by avoid at tick 2" in caplog.text


def test_runner_does_not_call_preempted_when_the_behaviour_yielded():
    n, b = runner()
    tick(n, 1, "cruise")
    tick(n, 2, "avoid", active=False)
    assert "preempted avoid" not in b.calls and n.preemptions == 0


def test_a_failing_preempted_hook_is_counted_and_the_runner_goes_on():
    n, b = runner(fail=True)
    tick(n, 1, "cruise")
    tick(n, 2, "avoid")
    tick(n, 3, "avoid")
    assert n.hook_failures == 1 and b.calls[-1] == "update 3"
    assert [d.tick for d in n.pub.sent] == [1, 2, 3]


def test_a_reset_initialises_and_forgets_the_spell_of_control():
    n, b = runner()
    tick(n, 1, "cruise")
    tick(n, 0, "avoid", epoch=E2)  # a new run: cruise never had the control in it
    assert b.calls.count("initialise") == 2 and n.preemptions == 0


def test_hostile_statuses_are_counted_and_dropped():
    n, b = runner()
    tick(n, 500, "cruise")
    n("k/arbiter/status", status_at(900, [("cruise", 10)], epoch=E2, winner="avoid"))  # old run
    n("k/arbiter/status", status_at(2**40, [("cruise", 10)], epoch=E1, winner="avoid"))  # ahead
    other = status_at(501, [("cruise", 10)], epoch=E1, winner="avoid")
    other.robot = "r1"
    n("k/arbiter/status", other)
    assert len(n.rejected) == 3 and n.preemptions == 0
    n("k/arbiter/status", status_at(499, [("cruise", 10)], epoch=E1, winner="avoid"))  # late
    assert n.preemptions == 0 and b.calls.count("initialise") == 1
