"""The seed's goal on every map: 6,000 ticks, >= 0.10 m clearance, no collision, all win.

Runs the in-process loop (Simulator + behaviours + resolver, no Zenoh), seed 1.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import corpus_map

from brooks.launch.inprocess import run

WORLDS = ["arena", "triangle.map", "ActivMediaLab.map", "office.map"]  # built-in, then corpus


@pytest.mark.timeout(120)
@pytest.mark.parametrize("world", WORLDS, ids=lambda w: Path(w).stem)
def test_keeps_clear_and_every_behaviour_wins(world):
    s = run(world if world == "arena" else str(corpus_map(world)), ticks=6000, seed=1)
    assert s.ticks == 6000
    assert s.collisions == 0
    assert s.min_clearance >= 0.10, f"min clearance {s.min_clearance:.3f} m at {s.worst_tick}"
    assert {"avoid", "follow", "wander"} <= {k for k, v in s.wins.items() if v > 0}
    assert s.distance > 20.0  # it explores rather than cowering
