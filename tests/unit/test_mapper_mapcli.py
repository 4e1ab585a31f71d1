"""The ``brooks map`` CLI: info, render, convert, and a bad file or flag."""

import pytest
from brooks.services.mapper import mapcli
from PIL import Image

from brooks.mapfile import load_map


def test_cli_info_render_convert(tmp_path, capsys):
    assert mapcli.cli(["info", "octagon"]) == 0
    out = capsys.readouterr().out
    assert "lines: 12" in out and "start_pose: 6.000 3.350" in out
    assert mapcli.cli(["render", "octagon", "-o", str(tmp_path / "o.png")]) == 0
    assert Image.open(tmp_path / "o.png").size == (650, 650)  # (12 + 1) m at 50 px/m
    assert mapcli.cli(["render", "octagon", "-o", str(tmp_path / "s.png"), "--scale", "10"]) == 0
    assert Image.open(tmp_path / "s.png").size == (130, 130)
    assert mapcli.cli(["convert", "square", "-o", str(tmp_path / "s.map")]) == 0
    assert load_map(tmp_path / "s.map").lines == load_map("square").lines


def test_cli_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.map"
    bad.write_text("2D-Map\nLINES\n1 2 x 4\n")
    assert mapcli.cli(["info", str(bad)]) == 2
    assert f"{bad}:3:" in capsys.readouterr().err
    assert mapcli.cli(["render", str(bad), "-o", str(tmp_path / "b.png")]) == 2
    assert not (tmp_path / "b.png").exists()
    with pytest.raises(SystemExit) as exc:
        mapcli.cli(["render", str(bad)])  # -o missing
    assert exc.value.code == 2


@pytest.mark.parametrize("flags", [["--scale", "0"], ["--scale", "inf"], ["--scale", "x"]])
def test_cli_bad_scale_exits_2(tmp_path, flags):
    with pytest.raises(SystemExit) as exc:
        mapcli.cli(["render", "octagon", "-o", str(tmp_path / "o.png"), *flags])
    assert exc.value.code == 2
