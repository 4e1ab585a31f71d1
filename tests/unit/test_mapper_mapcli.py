"""The ``brooks map`` CLI: info, render (alone and over the true walls), convert, and a bad
file or flag."""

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


def _trace(path, rows):
    path.write_text("tick,robot,x,y,clearance,winner\n" + "".join(rows))
    return path


def test_render_over_the_true_walls_with_the_path(tmp_path, capsys):
    """The learned map (here: the square's walls) over the octagon, with a two-tick path: the
    run figure (wider than the plain picture, with the path's follow blue in it)."""
    trace = _trace(
        tmp_path / "trace.csv", ["0,r0,2.0,2.0,0.4,follow\n", "1,r0,3.0,2.0,0.5,follow\n"]
    )
    out = tmp_path / "over.png"
    assert (
        mapcli.cli(["render", "square", "--over", "octagon", "--trace", str(trace), "-o", str(out)])
        == 0
    )
    img = Image.open(out).convert("RGB")
    assert img.size[0] > 1300 and f"wrote {out}" in capsys.readouterr().out
    assert (31, 119, 180) in {c for _, c in img.getcolors(1 << 20)}  # follow's colour
    assert mapcli.cli(["render", "square", "--over", "octagon", "-o", str(tmp_path / "o.png")]) == 0


def test_render_over_refuses_bad_inputs_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.map"
    bad.write_text("2D-Map\nLINES\n1 2 x 4\n")
    out = str(tmp_path / "x.png")
    assert mapcli.cli(["render", "square", "--over", str(bad), "-o", out]) == 2
    assert f"{bad}:3: LINES row: not a number" in capsys.readouterr().err
    assert mapcli.cli(["render", "square", "--over", str(tmp_path / "no.map"), "-o", out]) == 2
    assert "no.map: cannot read" in capsys.readouterr().err
    trace = _trace(tmp_path / "t.csv", ["0,r0,2.0,2.0,0.4,follow\n", "1,r0,x,2.0,0.5,follow\n"])
    assert (
        mapcli.cli(["render", "square", "--over", "octagon", "--trace", str(trace), "-o", out]) == 2
    )
    assert f"{trace}:3: x: not a number" in capsys.readouterr().err
    assert mapcli.cli(["render", "square", "--trace", str(tmp_path / "no.csv"), "-o", out]) == 2
    assert "no.csv: cannot read" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
    nodir = str(tmp_path / "nodir" / "x.png")
    assert mapcli.cli(["render", "square", "--over", "octagon", "-o", nodir]) == 1
    assert "x.png: cannot write" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # --scale is the plain picture's
        mapcli.cli(["render", "square", "--over", "octagon", "--scale", "20", "-o", out])
    assert exc.value.code == 2
