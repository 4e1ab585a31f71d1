"""The runner's BehaviourNode under faults (no Zenoh): resets, far-future and foreign epochs."""

from __future__ import annotations

from brooks.services.behaviours.cruise import Cruise
from brooks.services.behaviours.runner import BehaviourNode, Pairer
from conftest import odom_at

from brooks.messages import Sonar
from brooks.robots import PEOPLEBOT

E1, E2 = 7, 8


def odom(tick, epoch=E1, robot="r0"):
    return odom_at(tick, robot, epoch)


def sonar(tick, epoch=E1, robot="r0"):
    return Sonar(
        robot=robot, tick=tick, t=tick * 0.1, ranges=[5.0] * 16, max_range=5.0, epoch=epoch
    )


class Counting(Cruise):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.inits = 0

    def initialise(self):
        super().initialise()
        self.inits += 1


class Pub:
    def __init__(self):
        self.sent = []

    def put(self, data):
        from brooks.codec import decode

        self.sent.append(decode(data))


def stepper():
    b = Counting()
    s = BehaviourNode(b, "r0")
    s.rejected = []
    s.reject = lambda key, why: s.rejected.append(why)
    pub = Pub()
    s.start(PEOPLEBOT.info("r0"), pub)
    return s, b, pub


def feed(s, tick, epoch=E1):
    s("k/odom", odom(tick, epoch))
    s("k/sonar", sonar(tick, epoch))


def test_first_message_and_every_reset_initialise_and_answer_tick_0_at_once():
    s, b, pub = stepper()
    for k in range(3215, 3221):
        feed(s, k)
    assert b.inits == 1 and [d.tick for d in pub.sent] == list(range(3215, 3221))
    assert {d.epoch for d in pub.sent} == {E1}
    s("k/odom", odom(3221))  # half a pair pending when the reset comes
    feed(s, 0, epoch=E2)
    assert b.inits == 2
    assert (pub.sent[-1].tick, pub.sent[-1].epoch) == (0, E2)
    assert s.pairer.odom == {} and s.pairer.sonar == {}


def test_far_future_tick_does_not_silence():
    s, b, pub = stepper()
    feed(s, 10)
    feed(s, 2**40)  # the gate drops both (counted)
    assert len(s.rejected) == 2 and "ahead" in s.rejected[0]
    feed(s, 11)
    assert pub.sent[-1].tick == 11
    # should a forged pair within reach get through, the real ticks still follow
    feed(s, 55)
    feed(s, 12)
    assert pub.sent[-1].tick == 12 and b.inits == 1


def test_pairer_forgets_an_implausible_newest_pair():
    p = Pairer()
    p.add(odom(2**40)), p.add(sonar(2**40))  # slipped through (a quiet gate believes anything)
    assert p.add(odom(12)) is None
    assert p.add(sonar(12)) is not None


def test_foreign_epoch_mid_run_is_dropped():
    s, b, pub = stepper()
    feed(s, 500)
    feed(s, 900, epoch=E2)
    assert len(s.rejected) == 2 and "old" in s.rejected[0]
    feed(s, 501)
    assert pub.sent[-1].tick == 501 and b.inits == 1


def test_other_robot_is_refused():
    s, _, pub = stepper()
    s("k/odom", odom(1, robot="r1"))
    s("k/sonar", sonar(1, robot="r1"))
    assert pub.sent == [] and len(s.rejected) == 2


def test_memory_bounded_with_one_stream():
    s, _, _ = stepper()
    for k in range(200):
        s("k/odom", odom(k))
    assert len(s.pairer.odom) <= Pairer.KEEP
