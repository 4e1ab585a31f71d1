"""The fading trail behind the robot: only the last TRAIL_S s of samples, newest segment in
TRAIL_NEW, oldest drawn one paler, so the page shows the robot moving and which way."""

from __future__ import annotations

import collections

import numpy as np
from brooks.viewer.robot import SAMPLE_DT, TRAIL_NEW, TRAIL_OLD, TRAIL_S, fading_trail


def test_the_trail_keeps_the_last_seconds_and_fades_with_age():
    n = int(2 * TRAIL_S / SAMPLE_DT)  # twice as much trail as is drawn
    trail = collections.deque((0.01 * i, 0.0) for i in range(n))
    seg, colours = fading_trail(trail)
    assert seg.shape == colours.shape == (round(TRAIL_S / SAMPLE_DT), 2, 3)
    assert seg.dtype == np.float32 and colours.dtype == np.uint8
    assert np.allclose(seg[-1, 1], [0.01 * (n - 1), 0.0, 0.0])  # ends at the newest sample
    assert tuple(colours[-1, 1]) == TRAIL_NEW
    assert tuple(colours[0, 0]) == TRAIL_OLD
    # paler with age: the distance from the newest colour grows towards the tail
    d = np.abs(colours[:, 0].astype(int) - np.asarray(TRAIL_NEW)).sum(axis=1)
    assert np.all(np.diff(d) <= 0) and d[0] > d[-1]


def test_a_short_trail_is_drawn_whole_and_a_single_sample_not_at_all():
    seg, colours = fading_trail([(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)])
    assert seg.shape == (2, 2, 3) and tuple(colours[-1, 1]) == TRAIL_NEW
    assert fading_trail([(0.0, 0.0)])[0].shape == (0, 2, 3)
    assert fading_trail([])[1].shape == (0, 2, 3)
