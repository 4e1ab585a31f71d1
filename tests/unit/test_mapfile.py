"""The .map parser on the real MobileSim maps, the built-in worlds and broken files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import corpus_map

from brooks.mapfile import BUILTIN, MapError, format_map, load_map, parse_map

# (file, LINES rows in the file, RobotHome in mm and degrees) as the files hold them.
REAL = [
    ("triangle.map", 9, (5090, 3580, 54)),
    ("ActivMediaLab.map", 71, (7760, 675, 0)),
    ("office.map", 101, (1000, 1498, 0)),
]


def count_rows(path: Path) -> int:
    rows, inside = 0, False
    for line in path.read_text().splitlines():
        if line.strip() in ("LINES", "DATA"):
            inside = line.strip() == "LINES"
        elif inside and line.strip():
            rows += 1
    return rows


@pytest.mark.parametrize("name,lines,home", REAL)
def test_real_maps_load(name, lines, home):
    path = corpus_map(name)
    data = load_map(path)
    assert len(data.lines) == lines == count_rows(path)
    x, y, th = data.start_pose()
    assert (round(x * 1000), round(y * 1000)) == home[:2]
    assert math.degrees(th) == pytest.approx(home[2])


@pytest.mark.parametrize("name", BUILTIN)
def test_builtin_worlds_load(name):
    data = load_map(name)
    assert len(data.lines) >= 8
    (x0, y0), (x1, y1) = data.bounds()
    x, y, _ = data.start_pose()
    assert x0 < x < x1 and y0 < y < y1


def test_tolerates_what_real_files_hold():
    text = (
        "2D-Map-Ex2\n"
        "Sources: \n"
        "NumLines: 99\n"  # a hint, but bigger than the rows: see truncated test
        'Cairn: Dock 100 200 -91.9 "" ICON "dock"  \n'
        'Cairn: ForbiddenArea 0 0 10 "" ICON "x" 0 0 500 500\n'
        "\n"
        "LINES   \n"
        "0 0 1000 0   \n"
        "5 5 5 5\n"
        "DATA\n"
        "1 2\n"
    ).replace("NumLines: 99", "NumLines: 2")
    data = parse_map(text, "t.map")
    assert len(data.lines) == 2 and data.lines[1] == (0.005, 0.005, 0.005, 0.005)
    assert data.points == [(0.001, 0.002)]
    x, y, th = data.start_pose()  # no RobotHome: the first Dock
    assert (x, y) == (0.1, 0.2) and math.degrees(th) == pytest.approx(-91.9)
    assert data.objects[1].extent == (0.0, 0.0, 0.5, 0.5)


def test_no_home_starts_at_centre():
    data = parse_map("2D-Map\nLINES\n0 0 4000 0\n4000 0 4000 2000\n", "c.map")
    assert data.start_pose() == (2.0, 1.0, 0.0)


@pytest.mark.parametrize(
    "text,line,reason",
    [
        ("", 1, "first line"),
        ("hello\nLINES\n", 1, "first line"),
        ("2D-Map\nLINES\n0 0 10\n", 3, "expected 4 numbers"),
        ("2D-Map\nLINES\n0 0 10 x\n", 3, "not a number"),
        ("2D-Map\nLINES\n0 0 10 nan\n", 3, "not finite"),
        ("2D-Map\nLINES\n0 0 1 1\nDATA\n5\n", 5, "expected 2 numbers"),
        ("2D-Map\nthis is not a header\n", 2, "Key: value"),
        ("2D-Map\nCairn: RobotHome 1 2\n", 2, "Cairn"),
        ("2D-Map\nNumLines: 3\nLINES\n0 0 1 1\n", 4, "truncated"),
    ],
)
def test_bad_maps_name_file_line_and_reason(text, line, reason):
    with pytest.raises(MapError) as err:
        parse_map(text, "bad.map")
    assert err.value.line == line
    assert reason in err.value.reason
    assert str(err.value).startswith(f"bad.map:{line}:")


def test_truncated_real_map(tmp_path):
    raw = corpus_map("office.map").read_text()
    cut = tmp_path / "office-cut.map"
    cut.write_text(raw[: len(raw) // 2])
    with pytest.raises(MapError) as err:
        load_map(cut)
    assert "office-cut.map" in str(err.value)


def test_garbled_real_map(tmp_path):
    raw = corpus_map("triangle.map").read_bytes()
    bad = tmp_path / "garbled.map"
    bad.write_bytes(raw[:120] + b"\x00\xff garbage \x01" + raw[120:])
    with pytest.raises(MapError):
        load_map(bad)


def test_missing_file():
    with pytest.raises(MapError, match="cannot read"):
        load_map("/nonexistent/x.map")


def test_format_round_trip():
    data = load_map(corpus_map("triangle.map"))
    back = parse_map(format_map(data), "rt.map")
    assert back.lines == data.lines
    assert back.start_pose() == pytest.approx(data.start_pose())
