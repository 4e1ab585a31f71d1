"""The sim's command line: flag checks exit 2 before any Zenoh work; --mode is shared."""

import pytest
from brooks.services.sim.options import parser
from brooks.services.sim.service import cli
from brooks.services.sim.simulator import SimConfig, Simulator

from brooks.mapfile import load_map
from brooks.messages import Command


@pytest.mark.parametrize(
    "argv",
    [
        ["--robots", "0"],
        ["--robots", "500"],  # does not fit the arena
        ["--start", "1,2"],
        ["--start", "1,nan,0"],
        ["--speed", "-1"],
        ["--dt", "0"],
        ["--odom-error", "2"],
        ["--mode", "fast"],
        ["--model", "roomba"],
        ["--sonar", "laser"],
        ["--ticks", "-3"],
        ["--map", "/nonexistent/x.map"],
    ],
)
def test_bad_flags_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_sim_mode_and_zenoh_mode_are_separate_flags():
    p = parser()
    args = p.parse_args(["--mode", "lockstep", "--zenoh-mode", "peer"])
    assert args.mode == "lockstep" and args.zenoh_mode == "peer"
    assert p.parse_args([]).mode == "realtime"


def test_p3dx_model_limits():
    s = Simulator(load_map("arena"), SimConfig(model="p3dx"))
    info = s.robot_info("r0")
    assert info.model == "p3dx" and info.radius == 0.25 and info.max_vel == 1.0
    for _ in range(40):  # 3.3 s of ramp to 1 m/s, then 0.7 s: 2.3 m, short of the box
        s.step([Command(robot="r0", tick=s.tick, t=s.t, v=2.0)])
    assert s.truth("r0").v == pytest.approx(1.0) and not s.truth("r0").collided
