"""The run-epoch rule (brooks.ticks.TickGate), with a hand-driven clock."""

from __future__ import annotations

from brooks.ticks import AHEAD, AHEAD_, FRESH, NEW, OK, OLD, QUIET_S, TickGate


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def gate() -> tuple[TickGate, Clock]:
    clock = Clock()
    return TickGate(clock=clock), clock


def test_first_message_starts_a_run_and_ticks_advance():
    g, _ = gate()
    assert g.admit(7, 3220) == NEW
    assert [g.admit(7, k) for k in (3221, 3222, 3222, 3100)] == [OK, OK, OK, OK]
    assert g.tick == 3222 and g.epochs == 1


def test_a_reset_is_a_new_epoch_at_once():
    g, _ = gate()
    g.admit(7, 3220)
    assert g.admit(8, 0) == NEW
    assert (g.epoch, g.tick, g.epochs) == (8, 0, 2)
    # a late message from before the reset is refused, the new run goes on
    assert g.admit(7, 3221) == OLD
    assert g.admit(8, 1) == OK


def test_far_future_ticks_are_refused_and_do_not_move_the_gate():
    g, _ = gate()
    g.admit(7, 10)
    for tick in (2**62, 10 + AHEAD + 1, 10**6):
        assert g.admit(7, tick) == AHEAD_
    assert g.tick == 10
    assert g.admit(7, 10 + AHEAD) == OK
    assert g.rejected == {OLD: 0, AHEAD_: 3}


def test_a_foreign_epoch_mid_run_is_refused():
    g, _ = gate()
    g.admit(7, 500)
    assert g.admit(12345, FRESH + 1) == OLD
    assert g.epoch == 7


def test_after_a_quiet_spell_the_next_message_is_believed():
    """A service that was stopped, or was fed a forged epoch, finds the real run again."""
    g, clock = gate()
    g.admit(666, 2**40)  # forged, but first: adopted
    assert g.admit(7, 5000) == OLD
    clock.now += QUIET_S + 0.01
    assert g.admit(7, 5001) == NEW
    assert g.admit(7, 5002) == OK
    clock.now += QUIET_S + 0.01
    assert g.admit(7, 9000) == OK  # a long gap in the same run: resynchronised
    assert g.tick == 9000


def test_current_is_new_or_ok():
    g, _ = gate()
    assert g.current(1, 0) and g.current(1, 1)
    assert not g.current(1, 2**50)
