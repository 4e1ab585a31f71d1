"""Pure helpers of the dashboard: geometry, colours, panel text, map downloads, CLI errors."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from brooks.viewer import panel, scene, text
from brooks.viewer.app import cli
from brooks.viewer.state import RobotState, Service, Snapshot
from PIL import Image

from brooks import mapimage
from brooks.mapfile import parse_map
from brooks.messages import ArbiterStatus, BehaviourStatus, Clock, Command, WorldInfo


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


ROW_KEYS = ("priority", "state", "alive", "answered", "active", "suppressed", "required")


def row(priority: int, state: str, alive: bool, active: bool = False, required=False) -> dict:
    """A RobotState behaviour row: answered when alive, never suppressed."""
    values = (priority, state, alive, alive, active, False, required)
    return dict(zip(ROW_KEYS, values, strict=True))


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
        "avoid": row(70, "TURN_LEFT", alive=True, active=True),
        "wander": row(50, "FORWARD", alive=False),
    }
    shown = text.behaviour_text(r)
    assert "winner: avoid" in shown
    assert "**command**: forward +0.025 m/s, heading change +2.356 rad (+135°)" in shown
    assert "| **avoid** | 70 | TURN\\_LEFT | alive |" in shown  # markdown-escaped underscore
    assert "| wander | 50 | FORWARD | dead |" in shown
    assert shown.index("avoid") < shown.index("wander")  # highest priority first


def test_clock_text():
    snap = Snapshot(None, Clock(tick=12, t=1.2, mode="lockstep", speed=0.0, paused=True), {}, 0)
    shown = text.clock_text(snap)
    assert "tick** 12" in shown and "lock-step" in shown and "paused" in shown
    assert "reset at" not in shown and "ignored" not in shown


def mapped_snapshot() -> Snapshot:
    """A snapshot whose r0 holds two map points (a third arrived after it was taken) and a line,
    in a world with one true wall."""
    r = RobotState("r0", points=[1.0, 2.0, -0.5, 0.25, 9.0, 9.0], lines=[0.0, 0.0, 3.0, 0.0])
    r.n_points = 4
    world = WorldInfo(
        name="w", walls=[0.0, -1.0, 3.0, -1.0], points=[], robots=["r0"], dt=0.1, mode="realtime"
    )
    return Snapshot(world, None, {"r0": r}, 0)


def test_map_download_round_trips_through_the_map_parser():
    filename, content, n = panel.map_download(mapped_snapshot(), "r0", "map")
    assert filename == "w-r0.map" and n == 2
    data = parse_map(content.decode())
    assert data.points == [(1.0, 2.0), (-0.5, 0.25)]  # only what the snapshot held
    assert data.lines == [(0.0, 0.0, 3.0, 0.0)]
    assert panel.map_download(mapped_snapshot(), "r9", "map") is None


def test_map_download_png_is_the_core_picture_over_the_true_walls():
    filename, content, n = panel.map_download(mapped_snapshot(), "r0", "png")
    assert filename == "w-r0.png" and n == 2
    img = np.asarray(Image.open(io.BytesIO(content)).convert("RGB"))
    assert img.shape[1] >= 1600  # the dashboard's PNG: 1,600 px wide at least (was 467 px)
    assert (img.sum(axis=2) == 0).sum() >= 2 * 9  # two black dots (grown with the scale)
    wall = (np.abs(img.astype(int) - mapimage.WALL).max(axis=2) == 0).sum(axis=0)
    line = (np.abs(img.astype(int) - mapimage.LINE).max(axis=2) == 0).sum(axis=0)
    assert wall.max() >= 10 and line.max() >= 6  # clear strokes: the wall 10+ px thick, line 6+
    empty = Snapshot(None, None, {"r0": RobotState("r0")}, 0)
    name, png, n = panel.map_download(empty, "r0", "png")  # empty map: still a PNG
    assert name == "map-r0.png" and n == 0 and Image.open(io.BytesIO(png)).format == "PNG"
    assert Image.open(io.BytesIO(png)).size[0] >= 1600


@pytest.mark.parametrize(
    "argv",
    [
        ["--port", "-1"],
        ["--port", "65536"],
        ["--port", "x"],
        ["--rate", "0"],
        ["--rate", "inf"],
        ["--rate", "61"],
        ["--point-size", "0"],
        ["--point-size", "nan"],
        ["--namespace", "a b"],
    ],
)
def test_bad_cli_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as exc:
        cli(argv)
    assert exc.value.code == 2


def test_plot_arrays_keep_nan_as_gaps_and_thin_to_plot_points():
    r = RobotState("r0")
    gap = range(100, 160)  # 12 s without a report
    r.plot.extend((k * 0.2, math.nan if k in gap else 0.1, 1.0, 0.5) for k in range(300))
    (t, err), (t2, near, clear) = panel.plot_arrays(r)
    assert np.isfinite(t).all() and (err[np.isfinite(err)] == 0.1).all()
    assert np.isnan(err[(t >= 20.0) & (t < 32.0)]).all() and np.isfinite(err[t >= 32.0]).all()
    assert len(t2) <= panel.PLOT_POINTS and len(t2) >= panel.PLOT_POINTS - 1
    assert (np.diff(t2) > 0).all() and (near == 1.0).all() and (clear == 0.5).all()
    empty = panel.plot_arrays(None)
    assert all(len(a) == 2 for a in empty[0] + empty[1])  # uPlot needs two points
    assert np.isnan(empty[0][1]).all() and np.isnan(empty[1][1]).all()  # and no made-up value


def test_plot_scales_set_the_y_range_from_finite_values_rounded_out():
    nan = math.nan
    s = panel.plot_scales([np.array([nan, nan, -0.07, 0.12])])  # a gap first: uPlot's auto fails
    assert s["y"] == {"auto": False, "range": (-0.2, 0.2)}
    assert s["x"] == {"time": False, "auto": True}
    two = panel.plot_scales([np.array([nan, 0.42]), np.array([0.31, 1.55])])
    assert two["y"]["range"] == (0.2, 1.6)  # both series; half a step (0.05 m) of margin at least
    assert panel.plot_scales([np.array([nan, nan])])["y"] == {"auto": True}  # nothing reported
    for v in (0.15, 0.0, -0.3, 2.0):
        lo, hi = panel.plot_scales([np.array([v, v])])["y"]["range"]
        assert lo <= v - panel.Y_STEP / 2 + 1e-9 and hi >= v + panel.Y_STEP / 2 - 1e-9
        assert hi - lo <= 3 * panel.Y_STEP + 1e-9


def test_missing_required_behaviour_and_a_silent_arbiter_are_said_in_the_panel():
    r = RobotState("r0")
    r.status = ArbiterStatus(
        robot="r0",
        tick=50,
        t=5.0,
        winner="",
        behaviours=[],
        cmd=Command(robot="r0", tick=50, t=5.0, v=0.0, rot_vel=0.0),
        epoch=9,
        missing=["avoid"],
    )
    r.behaviours = {"avoid": row(70, "S", alive=False, required=True)}
    now = Clock(tick=71, t=7.1, mode="realtime", speed=1.0, paused=False, epoch=9)
    shown = text.behaviour_text(r, now)
    assert "**STOP: required behaviour missing: avoid**" in shown
    assert "winner: none" in shown and "forward +0.000 m/s, turn rate +0.00 rad/s" in shown
    assert "| avoid | 70 | S | dead, required |" in shown
    assert "**arbiter silent**: its last status is 21 ticks old" in shown
    fresh = Clock(tick=70, t=7.0, mode="realtime", speed=1.0, paused=False, epoch=9)
    assert "arbiter silent" not in text.behaviour_text(r, fresh)  # 20 ticks: within bounds
    other_run = Clock(tick=900, t=90.0, mode="realtime", speed=1.0, paused=False, epoch=10)
    assert "arbiter silent" not in text.behaviour_text(r, other_run)


def test_controls_cover_the_arbiters_rows_and_the_supervisors_behaviours_of_that_robot():
    r0, r1 = RobotState("r0"), RobotState("r1")
    r0.behaviours = {"avoid": {}, "follow": {}}
    services = [
        Service("sim", "sim", "", "running", 0),
        Service("avoid", "behaviour", "avoid", "running", 0),
        Service("wander", "behaviour", "wander", "stopped", 0),  # killed: keeps its buttons
        Service("wander.r1", "behaviour", "wander", "running", 0),
    ]
    snap = Snapshot(None, None, {"r0": r0, "r1": r1}, 1, services=services)
    assert panel.control_names(r0, snap) == ["avoid", "follow", "wander"]
    assert panel.control_names(r1, snap) == ["wander"]
    r0.behaviours = {f"b{i:03d}": {} for i in range(100)}
    assert len(panel.control_names(r0, snap)) == 32
