"""Pure helpers of the dashboard: geometry, colours, panel text, map downloads, CLI errors."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from PIL import Image

from brooks.mapfile import parse_map
from brooks.messages import ArbiterStatus, BehaviourStatus, Clock, Command
from viewer import actions, panel, scene
from viewer.app import cli
from viewer.state import RobotState, Snapshot


def test_segments_and_circle_shapes():
    seg = scene.segments([0, 0, 1, 0, 1, 0, 1, 1], z=0.5)
    assert seg.shape == (2, 2, 3)
    assert seg[1, 1].tolist() == [1, 1, 0.5]
    c = scene.circle(0.34, 24)
    assert c.shape == (25, 2, 3)  # 24 ring segments + the heading stroke
    assert np.allclose(np.linalg.norm(c[:24, 0, :2], axis=1), 0.34, atol=1e-6)


def test_ray_colours_run_from_red_near_to_green_far():
    col = scene.ray_colours([0.0, 5.0], 5.0)
    assert col.shape == (2, 2, 3)
    assert col[0, 0].tolist() == scene.NEAR.tolist()
    assert col[1, 0].tolist() == scene.FAR.tolist()


def test_wxyz_z_is_a_rotation_about_z():
    w, x, y, z = scene.wxyz_z(math.pi / 2)
    assert math.isclose(w, math.cos(math.pi / 4)) and x == y == 0
    assert math.isclose(z, math.sin(math.pi / 4))


def test_view_height_fits_the_walls():
    cx, cy, h = scene.view_height([0, 0, 10, 0, 10, 0, 10, 4])
    assert cy == 2.0 and cx >= 5.0  # aimed right of centre (the panel covers the right)
    half_view = h * math.tan(scene.FOV / 2)
    assert half_view >= 5.0


def test_behaviour_text_shows_winner_table_and_dead_rows():
    r = RobotState("r0")
    rows = [
        BehaviourStatus(
            name="avoid",
            priority=70,
            state="TURN_LEFT",
            alive=True,
            answered=True,
            active=True,
            suppressed=False,
        )
    ]
    r.status = ArbiterStatus(
        robot="r0",
        tick=7,
        t=0.7,
        winner="avoid",
        behaviours=rows,
        cmd=Command(robot="r0", tick=7, t=0.7, v=0.025, heading=2.356),
    )
    r.behaviours = {
        "avoid": dict(
            priority=70, state="TURN_LEFT", alive=True, answered=True, active=True, suppressed=False
        ),
        "wander": dict(
            priority=50,
            state="FORWARD",
            alive=False,
            answered=False,
            active=False,
            suppressed=False,
        ),
    }
    text = panel.behaviour_text(r)
    assert "winner: avoid" in text
    assert "heading +135°" in text
    assert "| **avoid** | 70 | TURN_LEFT | alive |" in text
    assert "| wander | 50 | FORWARD | dead |" in text
    assert text.index("avoid") < text.index("wander")  # highest priority first


def test_clock_text():
    snap = Snapshot(None, Clock(tick=12, t=1.2, mode="lockstep", speed=0.0, paused=True), {}, 0)
    text = panel.clock_text(snap)
    assert "tick** 12" in text and "lock-step" in text and "paused" in text


def test_map_file_round_trips_through_the_map_parser():
    text = actions.map_file("m", [1.0, 2.0, -0.5, 0.25], [0.0, 0.0, 3.0, 0.0]).decode()
    data = parse_map(text)
    assert data.points == [(1.0, 2.0), (-0.5, 0.25)]
    assert data.lines == [(0.0, 0.0, 3.0, 0.0)]


def test_render_png_draws_points_in_black_on_white():
    png = actions.render_png([0.0, 0.0, 2.0, 1.0], [], scale=50.0)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    assert img.shape[1] == int((2.0 + 1.0) * 50) + 1  # x extent plus two 0.5 m margins
    black = (img.sum(axis=2) == 0).sum()
    assert black >= 2 * 9  # two 3x3 dots
    assert (img[0, 0] == 255).all()
    assert actions.render_png([], [])  # empty map: still a PNG


def test_registered_behaviours_lists_the_seed_behaviours():
    names = actions.registered_behaviours()
    assert {"avoid", "follow", "wander"} <= set(names)


@pytest.mark.parametrize(
    "argv", [["--port", "-1"], ["--rate", "0"], ["--port", "x"], ["--namespace", "a b"]]
)
def test_bad_cli_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as exc:
        cli(argv)
    assert exc.value.code == 2


def test_plot_arrays_leave_out_nan_and_thin_to_plot_points():
    r = RobotState("r0")
    r.plot.extend((k * 0.2, math.nan if k % 2 else 0.1, 1.0, 0.5) for k in range(300))
    (t, err), (t2, sonar, clear) = panel.plot_arrays(r)
    assert np.isfinite(err).all() and np.isfinite(t).all()
    assert len(t2) <= panel.PLOT_POINTS and len(t2) >= panel.PLOT_POINTS - 1
    assert (np.diff(t2) > 0).all()
    empty = panel.plot_arrays(None)
    assert all(len(a) == 2 for a in empty[0] + empty[1])  # uPlot needs two points
