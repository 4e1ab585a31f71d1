"""Export round trip through brooks.mapfile.load_map, PNG rendering and the `brooks map` CLI."""

import math

import numpy as np
import pytest
from brooks.services.mapper import mapcli
from brooks.services.mapper.export import render_png, save_map, save_snapshot, to_mapdata
from PIL import Image

from brooks.mapfile import load_map
from brooks.messages import MapSnapshot


def test_map_round_trip(tmp_path):
    lines = [0.0, 0.0, 4.0, 0.0, 4.0, 0.0, 4.0, 3.0]
    xy = [1.0, 0.01, 2.5, -0.02, 4.01, 1.5]
    data = to_mapdata(xy, lines, home=(1.0, 1.5, math.pi / 2))
    path = tmp_path / "learned.map"
    save_map(data, path)
    back = load_map(path)
    assert np.allclose(back.lines, np.reshape(lines, (-1, 4)), atol=0.0005)
    assert np.allclose(back.points, np.reshape(xy, (-1, 2)), atol=0.0005)
    assert back.start_pose() == pytest.approx((1.0, 1.5, math.pi / 2), abs=1e-3)


def test_snapshot_to_png_and_map(tmp_path):
    snap = MapSnapshot("r0", 10, 3, [1.0, 1.0, 2.0, 2.0], [0.0, 0.0, 3.0, 0.0])
    save_snapshot(snap, tmp_path / "m.png")
    img = Image.open(tmp_path / "m.png")
    assert img.size[0] > img.size[1] > 0
    save_snapshot(snap, tmp_path / "m.map")
    assert len(load_map(tmp_path / "m.map").lines) == 1


def test_render_draws_y_up():
    data = to_mapdata([], [0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 2.0])
    img = render_png(data, scale=10, margin=0.5)
    a = np.asarray(img)
    red = (a[..., 0] > 200) & (a[..., 1] < 100)
    rows, cols = np.nonzero(red)
    assert rows.max() >= img.size[1] - 8  # the y = 0 wall is at the bottom
    assert cols.min() <= 8  # the x = 0 wall at the left


def test_cli_info_render_convert(tmp_path, capsys):
    assert mapcli.cli(["info", "octagon"]) == 0
    out = capsys.readouterr().out
    assert "lines: 12" in out and "start_pose: 6.000 3.350" in out
    assert mapcli.cli(["render", "octagon", "-o", str(tmp_path / "o.png")]) == 0
    assert Image.open(tmp_path / "o.png").size == (650, 650)  # (12 + 1) m at 50 px/m
    assert mapcli.cli(["convert", "square", "-o", str(tmp_path / "s.map")]) == 0
    assert load_map(tmp_path / "s.map").lines == load_map("square").lines


def test_cli_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.map"
    bad.write_text("2D-Map\nLINES\n1 2 x 4\n")
    assert mapcli.cli(["info", str(bad)]) == 2
    assert f"{bad}:3:" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        mapcli.cli(["render", str(bad)])  # -o missing
    assert exc.value.code == 2
