"""``brooks run``'s recorder with several robots: one robot's Truth overtaken by another's (Zenoh
callbacks on several threads) is not a reset. Before, a same-epoch tick that went back started a
new segment, numbered the run two steps ahead and ended it early (seen in 3-, 10- and 50-robot
runs at load 20-65, both layouts: trace rows with truth only, ``resets_seen`` 1)."""

from __future__ import annotations

from tests.unit.test_run_record import _recorder, _Sample, _truth


def test_an_overtaken_truth_of_the_same_epoch_stays_in_its_run():
    rec = _recorder(ticks=10, robots=("r0", "r1"))
    order = [(0, "r0"), (0, "r1"), (1, "r1"), (1, "r0"), (2, "r1"), (3, "r1"), (2, "r0")]
    order += [(k, r) for k in range(3, 11) for r in ("r0", "r1") if (k, r) != (3, "r1")]
    for tick, robot in order:
        rec._on_truth(_Sample(_truth(tick, 7, robot)))
    assert len(rec.segments) == 1
    assert sorted(rec.truth) == sorted((r, k) for k in range(11) for r in ("r0", "r1"))
    assert all(t.tick == k for (r, k), t in rec.truth.items())
    assert rec.step == 10 and rec.done.is_set()


def test_a_new_epoch_is_still_a_new_run_and_epoch_0_still_cuts_where_the_tick_goes_back():
    rec = _recorder(ticks=20)
    for epoch, tick in ((7, 0), (7, 1), (7, 2), (9, 0), (9, 1)):
        rec._on_truth(_Sample(_truth(tick, epoch)))
    assert len(rec.segments) == 2 and rec.step == 4
    rec = _recorder(ticks=20)
    for tick in (0, 1, 2, 0, 1):
        rec._on_truth(_Sample(_truth(tick, 0)))
    assert len(rec.segments) == 2 and rec.step == 4
