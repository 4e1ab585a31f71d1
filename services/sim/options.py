"""The simulator service's settings and its command-line flags (docs/simulator.md)."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from brooks.services.sim.simulator import SimConfig
from brooks.services.sim.sonar import SonarParams

from brooks import node
from brooks.robots import MODELS

SIM_MODES = ("realtime", "lockstep")


@dataclass
class SimOptions:
    """The service's settings; the CLI flags map one to one (docs/simulator.md). The run's
    defaults are ``SimConfig``'s own, read from it, not copied."""

    map: str = "arena"
    model: str = SimConfig.model
    robots: int = SimConfig.robots
    seed: int = SimConfig.seed
    mode: str = "realtime"  # or "lockstep"
    speed: float = 1.0  # real-time factor
    dt: float = SimConfig.dt  # s
    substeps: int = SimConfig.substeps
    lockstep_timeout: float = 2.0  # s wall
    watchdog: float = SimConfig.watchdog  # s sim time
    sonar: str = SonarParams.mode  # "cone" or "ray"
    odom_error: float | None = SimConfig.odom_error  # fraction; None: the model's
    start: tuple[float, float, float] | None = SimConfig.start  # r0 pose, m m rad
    ticks: int = 0  # stop after this many ticks; 0: run until stopped
    pause_at: int = 0  # pause (and keep serving) once this tick is published; 0: never

    def sim_config(self) -> SimConfig:
        """The ``Simulator``'s part of these settings."""
        return SimConfig(
            model=self.model,
            robots=self.robots,
            seed=self.seed,
            dt=self.dt,
            substeps=self.substeps,
            watchdog=self.watchdog,
            odom_error=self.odom_error,
            start=self.start,
            sonar=SonarParams(mode=self.sonar),
        )


def _start(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Y,THETA numbers") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Y,THETA (m, m, rad)")
    return values


def parser() -> argparse.ArgumentParser:
    """``brooks sim``'s flags: every ``SimOptions`` field, the log level and the bus's."""
    p = node.parser("brooks sim", "The Brooks simulator service (docs/simulator.md).", "sim")
    d = SimOptions()
    p.add_argument("--map", default=d.map, help="built-in arena, octagon, square or a .map path")
    p.add_argument("--model", choices=sorted(MODELS), default=d.model)
    p.add_argument("--robots", type=node.positive(int), default=d.robots)
    p.add_argument("--seed", type=int, default=d.seed, help="random seed of the run")
    p.add_argument("--mode", choices=SIM_MODES, default=d.mode, help="clock mode")
    p.add_argument("--speed", type=node.positive(float), default=d.speed, help="real-time factor")
    p.add_argument("--dt", type=node.positive(float), default=d.dt, help="control period, s")
    p.add_argument("--substeps", type=node.positive(int), default=d.substeps)
    p.add_argument(
        "--lockstep-timeout",
        type=node.positive(float),
        default=d.lockstep_timeout,
        help="s (wall) to wait for controllers each tick",
    )
    p.add_argument(
        "--watchdog",
        type=node.positive(float),
        default=d.watchdog,
        help="s (sim) after which a command is stale and the robot stops",
    )
    p.add_argument("--sonar", choices=["cone", "ray"], default=d.sonar)
    p.add_argument(
        "--odom-error",
        type=node.number(float, 0.0, 1.0, open_high=True),
        default=None,
        help="uniform +- fraction of each tick's distance and turn (default: model's)",
    )
    p.add_argument(
        "--start",
        type=_start,
        default=None,
        metavar="X,Y,THETA",
        help="r0's start pose, m, m, rad (default: the map's RobotHome)",
    )
    p.add_argument(
        "--ticks", type=node.number(int, 0), default=0, help="stop after N ticks (0: forever)"
    )
    p.add_argument(
        "--pause-at",
        type=node.number(int, 0),
        default=0,
        metavar="N",
        help="pause once tick N is published, so a run ends on an exact tick",
    )
    return p
