"""The cone-model occupancy grid: free cone, occupied arc, no-echo beams, growth, arc refinement,
and echoes confirmed or rejected by it."""

import math

import numpy as np
import pytest
from brooks.services.mapper.grid import GridPoints, OccupancyGrid

HALF = math.radians(15.0)


def beam(grid, x, y, heading, d, max_range=5.0):
    grid.update([(x, y)], [heading], [d], max_range)


def cell(grid, x, y):
    """Log-odds of the cell holding (x, y) (``at`` interpolates between cell centres)."""
    i = math.floor((y - grid.y0) / grid.res)  # as the grid computes it
    j = math.floor((x - grid.x0) / grid.res)
    return float(grid.logodds[i, j])


def test_one_beam_free_cone_occupied_arc_nothing_beyond():
    g = OccupancyGrid(res=0.05)
    beam(g, 0.0, 0.0, 0.0, 2.0)
    assert cell(g, 1.0, 0.0) < 0  # on the axis, nearer than the echo: free
    assert cell(g, 1.0, 0.2) < 0  # 11 degrees off the axis, still in the cone
    assert cell(g, 2.0, 0.0) > 0  # on the arc
    arc = 2.0 * np.array([math.cos(0.2), math.sin(0.2)])  # 11 degrees off, on the arc
    assert cell(g, *arc) > 0
    assert cell(g, 2.0, 0.0) > cell(g, *arc)  # the axis is believed most
    assert cell(g, 1.0, 0.0) < cell(g, 1.0, 0.2)  # and so is its free space
    assert cell(g, 2.2, 0.0) == 0  # beyond the echo: unknown
    assert cell(g, 1.0, 0.4) == 0  # outside the cone (22 degrees)
    assert cell(g, -1.0, 0.0) == 0  # behind the transducer
    assert g.beams == 1


def test_no_echo_marks_only_a_short_free_cone():
    g = OccupancyGrid(res=0.05, noecho_free=1.5)
    beam(g, 0.0, 0.0, math.pi / 2, 5.0)  # max range: no echo
    assert cell(g, 0.0, 1.0) < 0
    assert cell(g, 0.0, 2.0) == 0
    assert (g.logodds <= 0).all()


def test_log_odds_are_clamped_and_growth_keeps_what_was_learned():
    g = OccupancyGrid(res=0.1, clamp=2.0, margin=1.0)
    for _ in range(20):
        beam(g, 0.0, 0.0, 0.0, 1.0)
    assert cell(g, 1.0, 0.0) == pytest.approx(2.0)
    assert cell(g, 0.5, 0.0) == pytest.approx(-2.0)
    shape = g.shape
    beam(g, 30.0, -20.0, 0.0, 1.0)  # far away: the grid grows
    assert g.shape[0] > shape[0] and g.shape[1] > shape[1]
    assert cell(g, 1.0, 0.0) == pytest.approx(2.0)
    assert cell(g, 31.0, -20.0) > 0
    with pytest.raises(ValueError):
        OccupancyGrid(res=0.0)


def test_crossing_arcs_put_an_oblique_echo_on_the_wall():
    # a wall along y = 1; a transducer at the origin looks 20 degrees off the wall's normal, so
    # its cone's nearest wall point is at the cone's edge (5 degrees off the normal). On the
    # axis that echo would be 6 cm short of the wall; the views square on to the wall from
    # along it make the arc's edge the most occupied point.
    g = OccupancyGrid(res=0.05)
    for x in np.arange(-1.0, 1.01, 0.1):
        beam(g, x, 0.0, math.pi / 2, 1.0)  # square on to the wall: echo at 1 m
    head, d = math.pi / 2 - math.radians(20.0), 1.0 / math.cos(math.radians(5.0))
    assert 1.0 - d * math.sin(head) > 0.05  # the report's point, on the axis
    pts, lo = g.refine([(0.0, 0.0)], [head], [d])
    assert lo[0] > 1.0
    assert abs(pts[0, 1] - 1.0) < g.band  # on the wall, within the arc band (0.75 cells)
    assert abs(pts[0, 0] - d * math.sin(math.radians(5.0))) < 0.2  # near the edge, not 0.34 aside


def test_a_phantom_echo_in_known_free_space_is_rejected():
    ring = ([0.0], [0.0], [0.0])  # one transducer at the centre facing forwards
    gp = GridPoints(*ring, max_range=5.0, delay=3, threshold=1.0)
    pose = (0.0, 0.0, 0.0)
    got = []
    for k in range(12):
        d = 1.0 if k == 5 else 3.0  # a wall at 3 m; one spurious 1 m echo
        pts, idx = gp.add(pose, [d])
        got.append(pts)
    pts = np.vstack(got)
    assert gp.rejected >= 1  # the 1 m echo
    assert len(pts) == gp.accepted > 0
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1]), 3.0, atol=0.01)  # all on the wall's arc
    rest, _ = gp.flush()  # the last sweeps' echoes, still waiting
    assert len(rest) > 0 and gp.accepted + gp.rejected == 12


def test_points_wait_for_the_delay_and_carry_their_transducer():
    ring = ([0.0, 0.0], [0.1, -0.1], [math.pi / 2, -math.pi / 2])
    gp = GridPoints(*ring, max_range=5.0, delay=2, threshold=0.5)
    outs = [gp.add((float(x), 0.0, 0.0), [1.0, 5.0]) for x in np.arange(0.0, 1.0, 0.1)]
    assert len(outs[0][0]) == 0 and len(outs[1][0]) == 0  # sweeps 1, 2: still waiting
    idx = np.concatenate([o[1] for o in outs])
    pts = np.vstack([o[0] for o in outs])
    assert len(pts) > 0 and set(idx.tolist()) == {0}  # transducer 1 never had an echo
    assert np.allclose(pts[:, 1], 1.1, atol=0.03)  # within the arc's band (0.75 cells)


def test_odd_ranges_do_not_break_the_grid():
    g = OccupancyGrid(res=0.05)
    g.update([(0.0, 0.0)] * 3, [0.0, 1.0, 2.0], [-0.5, float("nan"), 0.0], 5.0)
    assert np.isfinite(g.logodds).all() and g.beams == 3
