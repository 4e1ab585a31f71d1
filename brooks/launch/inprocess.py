"""The "ARIA way" control loop: simulator, behaviours and resolver in one process, no Zenoh.

Each tick: every behaviour sees the tick's observation, the resolver merges their wishes, the
command answers that tick and the simulator steps. It is the fast way to tune behaviours and the
baseline of the distributed stack's benchmark. ``python -m brooks.launch.inprocess --map
arena --ticks 6000 --seed 1`` prints the run's figures.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import dataclass, field

from brooks.behaviour import Behaviour, Observation, load_behaviour
from brooks.mapfile import load_map
from brooks.services.arbiter.resolver import resolve
from brooks.services.sim.simulator import SimConfig, Simulator

DEFAULT_BEHAVIOURS = ("avoid", "follow", "wander")


@dataclass
class RunStats:
    """Figures of one run: clearance m (body to nearest obstacle, ground truth), wins, speed."""

    ticks: int = 0
    min_clearance: float = float("inf")
    collisions: int = 0  # ticks with a collision
    stalls: int = 0  # ticks with the stall flag
    wins: Counter = field(default_factory=Counter)  # behaviour name -> ticks won
    distance: float = 0.0  # m driven (ground truth)
    wall_s: float = 0.0  # s of wall-clock time
    worst_tick: int = -1  # tick of min_clearance

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.wall_s if self.wall_s > 0 else 0.0


def make_behaviours(names=DEFAULT_BEHAVIOURS, seed: int = 0) -> list[Behaviour]:
    """Instantiate registered behaviours (a ``seed`` goes to those that take one)."""
    out = []
    for i, name in enumerate(names):
        cls = load_behaviour(name)
        try:
            out.append(cls(seed=seed * 100 + i))
        except TypeError:
            out.append(cls())
    return out


def run(
    map_name: str = "arena",
    ticks: int = 6000,
    seed: int = 1,
    behaviours=None,
    config: SimConfig | None = None,
    robot: str = "r0",
) -> RunStats:
    """Run ``ticks`` control periods on one robot; return its figures."""
    sim = Simulator(load_map(map_name), config or SimConfig(seed=seed))
    behaviours = make_behaviours(seed=seed) if behaviours is None else behaviours
    info = sim.robot_info(robot)
    for b in behaviours:
        b.setup(info)
        b.initialise()
    stats = RunStats()
    start = time.perf_counter()
    truth = sim.truth(robot)
    for _ in range(ticks):
        odom, sonar = sim.odom(robot), sim.sonar(robot)
        obs = Observation.from_messages(info, odom, sonar)
        desires = []
        for b in behaviours:
            wish = b.update(obs)
            if wish is not None:
                desires.append(wish.to_desire(robot, b.name, obs.tick, obs.t, b.priority, b.state))
        res = resolve(desires)
        if res.winner:
            stats.wins[res.winner] += 1
        sim.step([res.command(robot, obs.tick, obs.t)])
        prev, truth = truth, sim.truth(robot)
        stats.ticks += 1
        stats.distance += ((truth.x - prev.x) ** 2 + (truth.y - prev.y) ** 2) ** 0.5
        stats.collisions += truth.collided
        stats.stalls += sim.odom(robot).stall
        if truth.clearance < stats.min_clearance:
            stats.min_clearance, stats.worst_tick = truth.clearance, truth.tick
    for b in behaviours:
        b.terminate()
    stats.wall_s = time.perf_counter() - start
    return stats


def cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m brooks.launch.inprocess")
    parser.add_argument("--map", default="arena")
    parser.add_argument("--ticks", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    s = run(args.map, args.ticks, args.seed)
    wins = ", ".join(f"{k} {v}" for k, v in sorted(s.wins.items()))
    print(
        f"{args.map}: {s.ticks} ticks, min clearance {s.min_clearance:.3f} m "
        f"(tick {s.worst_tick}), collisions {s.collisions}, stalls {s.stalls}, "
        f"distance {s.distance:.1f} m, wins: {wins}, {s.ticks_per_s:.0f} ticks/s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
