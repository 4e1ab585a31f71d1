"""The run figure (brooks/runplot.py): what it draws, and the trace reader's errors."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from brooks.mapfile import MapData, load_map
from brooks.runplot import COLOURS, LINE, TraceError, draw_run, read_trace


def _has(img: np.ndarray, colour: str, tol: int = 12) -> int:
    """Pixels within ``tol`` of ``colour`` in every channel."""
    want = np.array([round(255 * c) for c in to_rgb(colour)])
    return int((np.abs(img[:, :, :3].astype(int) - want) <= tol).all(axis=2).sum())


def test_the_path_is_coloured_by_its_winner_over_walls_and_map(tmp_path):
    """A straight path, follow for its first half and avoid for the second, in the octagon,
    with a map line: both colours, the map's red and the walls' black are in the picture."""
    world = load_map("octagon")
    rows = [
        {
            "tick": k,
            "robot": "r0",
            "x": 1.0 + 0.05 * k,
            "y": 2.0,
            "winner": "follow" if k < 100 else "avoid",
            "clearance": 1.0 - 0.001 * k,
        }
        for k in range(200)
    ]
    data = MapData("m", lines=[(0.0, 0.2, 12.0, 0.2)], points=[(3.0, 11.5), (3.1, 11.5)])
    draw_run(tmp_path / "run.png", world.lines, rows, data, "test")
    img = np.asarray(Image.open(tmp_path / "run.png").convert("RGB"))
    assert img.shape[1] > 1300  # 9 in at 150 dpi, plus the legend
    assert _has(img, COLOURS["follow"]) > 500 and _has(img, COLOURS["avoid"]) > 500
    assert _has(img, LINE) > 500 and _has(img, "black", tol=30) > 2000
    assert _has(img, "#2ca02c") > 50  # the start


def test_a_figure_without_a_path_or_map_is_still_written(tmp_path):
    draw_run(tmp_path / "empty.png")
    assert Image.open(tmp_path / "empty.png").format == "PNG"


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty.csv:1: empty file"),
        ("tick,robot,x\n0,r0,1\n", "empty.csv:1: header lacks column(s) y"),
        ("tick,robot,x,y\n0,r0,1,2\n1,r0,zz,2\n", "empty.csv:3: x: not a number: 'zz'"),
        ("tick,robot,x,y\n0,r0,1,nan\n", "empty.csv:2: y: not finite"),
        ("tick,robot,x,y\n0,r0,1\n", "empty.csv:2: 3 cells, the header has 4"),
        ("tick,robot,x,y\n0.5,r0,1,2\n", "empty.csv:2: tick: not a whole number"),
    ],
)
def test_a_bad_trace_is_refused_with_file_and_line(tmp_path, text, message):
    path = tmp_path / "empty.csv"
    path.write_text(text)
    with pytest.raises(TraceError) as err:
        read_trace(path)
    assert str(err.value).startswith(str(tmp_path / message))


def test_a_missing_trace_names_the_file(tmp_path):
    with pytest.raises(TraceError, match="nosuch.csv: cannot read: No such file"):
        read_trace(tmp_path / "nosuch.csv")


def test_no_path_is_drawn_across_a_reset(tmp_path):
    """A robot put back 14 m by a reset (two ticks far apart): no follow line across the
    picture, only the legend's; the same stretch driven in 0.05 m steps is a line."""

    def follow_pixels(xs) -> int:
        rows = [
            {"tick": k, "robot": "r0", "x": x, "y": x, "winner": "follow"} for k, x in enumerate(xs)
        ]
        draw_run(tmp_path / "j.png", [0, 0, 12, 0, 12, 0, 12, 12], rows)
        return _has(np.asarray(Image.open(tmp_path / "j.png").convert("RGB")), COLOURS["follow"])

    jumped = follow_pixels([1.0, 11.0, 11.05])
    driven = follow_pixels(list(np.arange(1.0, 11.0, 0.05)))
    assert jumped < 500 and driven > 3000
