"""Simulator speed: ticks per second for 1, 10 and 100 robots with full cone sonar, no Zenoh.

Each robot wanders with a trivial reactive rule read from its own sonar (cruise at 0.3 m/s on a
slow arc; turn on the spot when the front transducers see something within 0.6 m), so free
motion, near-wall pymunk stepping, contacts, sonar and odometry all take their share.
``step`` is ``Simulator.step`` alone (physics sub-steps, odometry, sonar for every robot and
clearance); ``+msgs`` adds building every robot's Odom, Sonar and Truth messages as the service
does each tick. The real-time ratio is ticks/s times dt (0.1 s): above 1 is faster than real
time. Run: ``.venv/bin/python bench/bench_sim.py`` (about 25 s).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from brooks.services.sim.simulator import SimConfig, Simulator  # noqa: E402
from brooks.services.sim.sonar import SonarParams  # noqa: E402

from brooks.mapfile import load_map  # noqa: E402
from brooks.messages import Command  # noqa: E402

BUDGET_S = 3.0
"""s of wall time spent measuring each figure."""


def measure(robots: int, map_name: str, messages: bool, sonar: str = "cone") -> tuple[float, float]:
    """(ticks per wall second, ticks per CPU second of this process)."""
    sim = Simulator(
        load_map(map_name), SimConfig(robots=robots, seed=1, sonar=SonarParams(mode=sonar))
    )
    cruise = [Command(robot=r, tick=0, t=0.0, v=0.3, rot_vel=0.15) for r in sim.names]
    turn = [Command(robot=r, tick=0, t=0.0, v=0.0, rot_vel=0.8) for r in sim.names]
    ticks, start, cpu = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < BUDGET_S:
        blocked = sim.ranges()[:, 2:6].min(axis=1) < 0.6
        cmds = [t if b else c for c, t, b in zip(cruise, turn, blocked, strict=True)]
        for c in cmds:
            c.tick = sim.tick
        sim.step(cmds)
        if messages:
            for r in sim.names:
                sim.odom(r), sim.sonar(r), sim.truth(r)
        ticks += 1
    return ticks / (time.perf_counter() - start), ticks / (time.process_time() - cpu)


def main() -> None:
    print("ticks/s by wall clock (cpu: per CPU-second of this process, robust to a busy machine)")
    print(
        f"{'robots':>6} {'map':>7} {'sonar':>5} {'step':>14} {'x real':>7} "
        f"{'+msgs':>14} {'x real':>7}"
    )
    for robots, map_name in ((1, "arena"), (10, "square"), (100, "square")):
        for sonar in ("cone", "ray") if robots == 1 else ("cone",):
            a, a_cpu = measure(robots, map_name, False, sonar)
            b, b_cpu = measure(robots, map_name, True, sonar)
            print(
                f"{robots:>6} {map_name:>7} {sonar:>5} {a:>6.0f} cpu {a_cpu:>5.0f} {a * 0.1:>7.1f}"
                f" {b:>6.0f} cpu {b_cpu:>5.0f} {b * 0.1:>7.1f}"
            )


if __name__ == "__main__":
    main()
