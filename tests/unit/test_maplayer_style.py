"""The dashboard's map layer: the density rule, thinning, chunk pacing and merging, on a real
(browserless) viser server."""

from __future__ import annotations

import numpy as np
import pytest
import viser
from brooks.viewer import maplayer
from brooks.viewer.maplayer import MapLayer, Thinner, point_style
from brooks.viewer.state import RobotState


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def test_denser_maps_draw_smaller_paler_points_within_the_bounds():
    sizes, tints = [], []
    for n in (10, 1_000, 10_000, 30_000, 100_000, 1_000_000):
        size, colour = point_style(n, 48.0, 0.03)
        sizes.append(size)
        tints.append(colour[1])  # green: 0 at full magenta, higher as it pales
    assert sizes == sorted(sizes, reverse=True) and tints == sorted(tints)
    assert sizes[0] == 0.03 and sizes[-1] == maplayer.SIZE_MIN
    assert tints[0] == 0 and tints[-1] == round((1 - maplayer.PALEST) * 255)
    assert point_style(26_000, 48.0, 0.03) == (0.015, (222, 102, 222))


def test_thinner_keeps_one_point_per_cell_across_batches_and_drops_non_finite():
    t = Thinner(0.01)
    a = np.array([[0.001, 0.001], [0.004, 0.009], [0.011, 0.0], [np.nan, 1.0]], np.float32)
    assert t.new(a).tolist() == a[[0, 2]].tolist()
    b = np.array([[0.002, 0.002], [-0.001, 0.0], [0.015, 0.005]], np.float32)
    assert t.new(b).tolist() == b[[1]].tolist()  # the other two fall in drawn cells
    assert t.dropped == 3


def robot(xy: list[float], epoch: int = 0) -> RobotState:
    r = RobotState("r0")
    r.points, r.n_points, r.map_epoch = xy, len(xy), epoch
    return r


def test_chunks_are_paced_restyled_and_merged(server, monkeypatch):
    monkeypatch.setattr(maplayer, "MAX_CHUNKS", 3)
    layer = MapLayer(server.scene, 0.03)
    layer.set_world([0.0, 0.0, 8.0, 0.0, 8.0, 6.0, 0.0, 6.0])
    xy: list[float] = []
    r = robot(xy)
    t = 0.0
    for i in range(5):
        xy.extend([0.05 * i, 1.0])
        r.n_points = len(xy)
        layer.update("r0", r, now=t)
        layer.update("r0", r, now=t + 0.1)  # within CHUNK_PERIOD: waits
        t += maplayer.CHUNK_PERIOD
    m = layer.maps["r0"]
    assert layer.chunks_sent == 5 and m.n_drawn == 5
    # the fourth chunk merged the first four into one node; the fifth is its own
    assert len(m.chunks) == 2 and len(m.parts) == 2 and len(m.parts[0]) == 4
    sizes = {h.point_size for h in m.chunks}
    assert sizes == {point_style(5, 48.0, 0.03)[0]}
    # float16 offsets from the chunk's centre, placed at its centre
    h = m.chunks[0]
    assert h.points.dtype == np.float16
    assert np.allclose(h.points[:, :2] + np.asarray(h.position[:2]), m.parts[0], atol=1e-3)


def test_a_dense_map_restyles_every_chunk_and_lines_follow_the_mapper(server):
    layer = MapLayer(server.scene, 0.03)
    layer.set_world([0.0, 0.0, 8.0, 0.0, 8.0, 6.0, 0.0, 6.0])
    rng = np.random.default_rng(0)
    xy = rng.uniform([0, 0], [8, 6], (500, 2)).reshape(-1).tolist()
    r = robot(xy)
    r.lines = [0.0, 0.0, 1.0, 1.0]
    layer.update("r0", r, now=0.0)
    first = layer.maps["r0"].chunks[0]
    assert first.point_size == 0.03
    more = rng.uniform([0, 0], [8, 6], (60_000, 2)).reshape(-1).tolist()
    r = robot(xy + more)
    r.lines = [0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 1.0]
    layer.update("r0", r, now=1.0)
    m = layer.maps["r0"]
    size, colour = m.style
    assert size < 0.03 and first.point_size == size and tuple(first.colors) == colour
    _, handle = layer.lines["r0"]
    assert handle.points.shape == (2, 2, 3) and handle.thickness_units == "screen"
    layer.remove("r0")
    assert "r0" not in layer.maps and "r0" not in layer.lines
