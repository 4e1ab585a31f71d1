"""The map core's writers: ``from_flat`` (flat lists to MapData), ``save_map`` (``.map`` or PNG by
suffix, round trip through ``load_map``) and the one PNG renderer ``brooks.mapimage``."""

import io
import math

import numpy as np
import pytest
from PIL import Image

from brooks import mapimage
from brooks.mapfile import MapData, from_flat, load_map, save_map
from brooks.mapimage import render_png
from brooks.messages import MapSnapshot


def picture(png: bytes) -> np.ndarray:
    """The RGB pixels of PNG bytes, rows top to bottom."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def test_map_round_trip(tmp_path):
    lines = [0.0, 0.0, 4.0, 0.0, 4.0, 0.0, 4.0, 3.0]
    xy = [1.0, 0.01, 2.5, -0.02, 4.01, 1.5]
    data = from_flat(xy, lines, home=(1.0, 1.5, math.pi / 2))
    path = tmp_path / "learned.map"
    save_map(data, path)
    back = load_map(path)
    assert np.allclose(back.lines, np.reshape(lines, (-1, 4)), atol=0.0005)
    assert np.allclose(back.points, np.reshape(xy, (-1, 2)), atol=0.0005)
    assert back.start_pose() == pytest.approx((1.0, 1.5, math.pi / 2), abs=1e-3)


def test_from_flat_takes_flat_and_2d_and_refuses_ragged():
    data = from_flat([1.0, 2.0, -0.5, 0.25], [[0.0, 0.0, 3.0, 0.0]], name="m")
    assert data.name == "m" and not data.objects
    assert data.points == [(1.0, 2.0), (-0.5, 0.25)]
    assert data.lines == [(0.0, 0.0, 3.0, 0.0)]
    with pytest.raises(ValueError):
        from_flat([1.0, 2.0, 3.0], [])


def test_snapshot_to_png_and_map(tmp_path):
    snap = MapSnapshot("r0", 10, 3, [1.0, 1.0, 2.0, 2.0], [0.0, 0.0, 3.0, 0.0])
    save_map(from_flat(snap.xy, snap.lines), tmp_path / "m.png")
    img = Image.open(tmp_path / "m.png")
    assert img.size == (200, 150)  # (3 + 1) x (2 + 1) m at 50 px/m
    save_map(from_flat(snap.xy, snap.lines), tmp_path / "m.map")
    assert len(load_map(tmp_path / "m.map").lines) == 1


def test_render_draws_y_up():
    data = from_flat([], [0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 2.0])
    a = picture(render_png(data, scale=10, margin=0.5))
    red = np.all(a == mapimage.LINE, axis=2)
    rows, cols = np.nonzero(red)
    assert rows.max() >= a.shape[0] - 8  # the y = 0 wall is at the bottom
    assert cols.min() <= 8  # the x = 0 wall at the left
    assert rows.min() <= 8  # the x = 0 wall reaches the top (y = 2 m)


def test_render_colours_one_scheme():
    """Walls grey, points black 3 x 3 dots, lines red, RobotHome green, on white."""
    data = from_flat([0.0, 2.0, 2.0, 2.0], [0.0, 1.0, 2.0, 1.0], home=(1.0, 0.0, 0.0))
    a = picture(render_png(data, walls=[0.0, 0.0, 2.0, 0.0], scale=50.0))
    assert a.shape[:2] == (150, 150)  # 2 x 2 m plus two 0.5 m margins at 50 px/m
    count = {
        name: np.all(a == getattr(mapimage, name), axis=2).sum()
        for name in ("BACKGROUND", "WALL", "POINT", "LINE", "HOME")
    }
    assert count["POINT"] == 2 * 9  # two 3 x 3 dots
    assert count["WALL"] > 2 * 100 and count["LINE"] > 2 * 100  # 2 m at 50 px/m, wide
    assert count["HOME"] > 0 and count["BACKGROUND"] > 0.9 * a.shape[0] * a.shape[1]
    assert (a[0, 0] == mapimage.BACKGROUND).all()


def test_render_caps_the_size_by_scaling_not_cropping():
    """A 200 m wall at 50 px/m would be 10,050 px: drawn at MAX_PX instead, ends included."""
    data = from_flat([], [0.0, 0.0, 200.0, 0.0])
    a = picture(render_png(data))
    assert a.shape[1] == mapimage.MAX_PX
    cols = np.nonzero(np.all(a == mapimage.LINE, axis=2))[1]
    assert cols.min() <= 20 and cols.max() >= mapimage.MAX_PX - 20  # both ends on the picture
    assert picture(render_png(data, max_px=500)).shape[1] == 500


def test_render_empty_map_and_bad_scale():
    assert picture(render_png(MapData("empty"))).shape[:2] == (50, 50)  # the 1 m of margins
    with pytest.raises(ValueError):
        render_png(MapData("x"), scale=0.0)
