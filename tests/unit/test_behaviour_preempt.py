"""PreemptWatch: the one rule for when a behaviour is told it was pre-empted."""

from brooks.behaviour import PreemptWatch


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
