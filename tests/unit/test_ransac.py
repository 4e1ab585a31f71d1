"""RANSAC wall extraction on synthetic walls with noise and outliers (seeded)."""

import math

import numpy as np
import pytest
from brooks.services.mapper.ransac import Line, LineMap, extract_lines

from brooks.mapfile import load_map
from brooks.mapmetrics import map_metrics

WALLS = np.array(load_map("octagon").lines)


def synth(n, noise=0.01, outliers=0.05, seed=1, walls=WALLS):
    """n points on the walls (uniform by length, Gaussian noise m) with a share of outliers."""
    rng = np.random.default_rng(seed)
    length = np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1])
    k = rng.choice(len(walls), n, p=length / length.sum())
    u = rng.random(n)
    p = walls[k, :2] + u[:, None] * (walls[k, 2:] - walls[k, :2]) + rng.normal(0, noise, (n, 2))
    m = int(n * outliers)
    p[:m] = rng.uniform(walls[:, [0, 2]].min(), walls[:, [0, 2]].max(), (m, 2))
    return rng.permutation(p)


def test_tls_fit_handles_a_vertical_line():
    pts = np.column_stack((np.full(50, 3.0), np.linspace(0, 2, 50)))
    line = Line.from_points(pts)
    x1, y1, x2, y2 = line.endpoints()
    assert x1 == pytest.approx(3.0) and x2 == pytest.approx(3.0)
    assert sorted((y1, y2)) == pytest.approx([0.0, 2.0])


def test_gap_splits_collinear_walls():
    a = np.column_stack((np.linspace(0, 2, 60), np.zeros(60)))
    b = np.column_stack((np.linspace(3, 5, 60), np.zeros(60)))
    segs = extract_lines(np.vstack((a, b)))
    assert len(segs) == 2
    xs = sorted(sorted((s[0], s[2])) for s in segs)
    assert xs[0] == pytest.approx([0, 2], abs=0.01) and xs[1] == pytest.approx([3, 5], abs=0.01)


@pytest.mark.parametrize("n", [2000, 10000, 100000])
def test_octagon_walls_recovered_with_noise_and_outliers(n):
    xy = synth(n)
    segs = extract_lines(xy)
    m = map_metrics(xy, segs, WALLS)
    assert m["map_line_coverage"] > 0.97
    assert m["map_line_false_frac"] < 0.05
    assert 12 <= len(segs) <= 14  # one per wall, maybe a stray piece


def test_incremental_matches_full_and_is_seeded():
    xy = synth(6000, seed=3)
    lm = LineMap(seed=7)
    for i in range(0, len(xy), 5):
        lm.add(xy[i : i + 5])
    m = map_metrics(xy, lm.segments(), WALLS)
    assert m["map_line_coverage"] > 0.95 and m["map_line_false_frac"] < 0.05
    assert len(lm.xy) == len(xy)
    again = LineMap(seed=7)
    for i in range(0, len(xy), 5):
        again.add(xy[i : i + 5])
    assert np.array_equal(again.segments(), lm.segments())


def test_pure_noise_gives_few_lines():
    rng = np.random.default_rng(5)
    segs = extract_lines(rng.uniform(0, 10, (3000, 2)))
    assert len(segs) <= 2


def test_merge_joins_overlapping_pieces():
    lm = LineMap()
    lm.add(np.column_stack((np.linspace(0, 2, 40), np.zeros(40))), extract=True)
    lm.add(np.column_stack((np.linspace(1.8, 4, 40), np.full(40, 0.02))), extract=True)
    segs = lm.segments()
    assert len(segs) == 1
    assert abs(segs[0, 2] - segs[0, 0]) == pytest.approx(4.0, abs=0.05)


def test_slanted_wall_angle():
    t = np.linspace(0, 3, 200)
    ang = math.radians(73)
    pts = np.column_stack((1 + t * math.cos(ang), 2 + t * math.sin(ang)))
    (seg,) = extract_lines(pts + np.random.default_rng(0).normal(0, 0.01, pts.shape))
    got = math.atan2(seg[3] - seg[1], seg[2] - seg[0]) % math.pi
    assert got == pytest.approx(ang, abs=math.radians(1))
