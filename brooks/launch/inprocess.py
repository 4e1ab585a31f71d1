"""The "ARIA way" control loop: simulator, behaviours and resolver in one process, no Zenoh.

Each tick: every behaviour sees the tick's observation, the resolver merges their wishes, the
command answers that tick and the simulator steps; a behaviour that had the control and lost it
to a higher priority while it still had an opinion is told so (``Behaviour.preempted``, by the
SDK's ``PreemptWatch``, as the distributed runner does). Behaviours are built as every launcher
builds them (``brooks.behaviour.make_behaviour``, seeds from ``behaviour_seed``), so a run
seed gives its behaviours the same seeds in process and distributed. It is the fast way to tune
behaviours and the baseline of the distributed stack's benchmark. ``python -m
brooks.launch.inprocess --map arena --ticks 6000 --seed 1`` prints the run's figures.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import dataclass, field

from brooks import node
from brooks.behaviour import (
    Behaviour,
    Observation,
    PreemptWatch,
    behaviour_seed,
    make_behaviour,
    parse_value,
)
from brooks.launch.table import DEFAULT_BEHAVIOURS, parse_params
from brooks.mapfile import MapError, load_map
from brooks.services.arbiter.resolver import resolve
from brooks.services.sim.simulator import SimConfig, Simulator


@dataclass
class RunStats:
    """Figures of one run: clearance m (body to nearest obstacle, ground truth), wins, speed."""

    ticks: int = 0
    min_clearance: float = float("inf")
    collisions: int = 0  # ticks with a collision
    stalls: int = 0  # ticks with the stall flag
    wins: Counter = field(default_factory=Counter)  # behaviour name -> ticks won
    preemptions: Counter = field(default_factory=Counter)  # behaviour name -> times pre-empted
    distance: float = 0.0  # m driven (ground truth)
    wall_s: float = 0.0  # s of wall-clock time
    worst_tick: int = -1  # tick of min_clearance

    @property
    def ticks_per_s(self) -> float:
        """Ticks per second of wall-clock time (0 before the run)."""
        return self.ticks / self.wall_s if self.wall_s > 0 else 0.0


def make_behaviours(
    names=DEFAULT_BEHAVIOURS, seed: int = 0, params: dict | None = None, robot_index: int = 0
) -> list[Behaviour]:
    """The registered behaviours ``names`` of robot ``robot_index`` in a run seeded ``seed``,
    each with its seed from ``behaviour_seed`` and its constructor parameters from
    ``params`` (impl -> key -> value); ValueError for parameters a class refuses."""
    params = params or {}
    return [
        make_behaviour(impl, params=params.get(impl), seed=behaviour_seed(seed, robot_index, j))
        for j, impl in enumerate(names)
    ]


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
    watches = [PreemptWatch(b.name) for b in behaviours]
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
        for b, watch in zip(behaviours, watches, strict=True):
            # active as the arbiter's status says it: the wish had a channel
            by = watch.see(res.winner, b.name in res.active)
            if by is not None:
                stats.preemptions[b.name] += 1
                b.preempted(by)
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


def behaviour_params(items: list[str]) -> dict[str, dict]:
    """``IMPL.KEY=VALUE`` items -> impl -> key -> value (a Python literal, as ``--param``);
    ValueError for anything malformed."""
    out: dict[str, dict] = {}
    for item in items:
        impl, dot, rest = item.partition(".")
        if not dot or not impl:
            raise ValueError(f"--param {item[:40]!r}: expected BEHAVIOUR.KEY=VALUE")
        for key, value in parse_params([rest]).items():
            out.setdefault(impl, {})[key] = parse_value(value)
    return out


def cli(argv: list[str]) -> int:
    """``python -m brooks.launch.inprocess``: one run, its figures on one line; exit 2 for a
    bad flag, map, behaviour or parameter."""
    parser = argparse.ArgumentParser(prog="python -m brooks.launch.inprocess", description=__doc__)
    parser.add_argument("--map", default="arena", help="built-in world or a .map path")
    parser.add_argument("--ticks", type=node.positive(int), default=6000)
    parser.add_argument("--seed", type=int, default=1, help="the run's random seed")
    parser.add_argument(
        "--behaviours", default=",".join(DEFAULT_BEHAVIOURS), help="comma list, in slot order"
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="BEHAVIOUR.KEY=VALUE",
        help="a behaviour's constructor argument, e.g. follow.setpoint=0.6 (repeatable)",
    )
    args = parser.parse_args(argv)
    names = tuple(b for b in args.behaviours.split(",") if b)
    try:
        load_map(args.map)
        behaviours = make_behaviours(names, args.seed, behaviour_params(args.param))
    except (MapError, KeyError, ValueError) as exc:
        parser.error(str(exc.args[0] if isinstance(exc, KeyError) else exc))
    s = run(args.map, args.ticks, args.seed, behaviours)
    wins = ", ".join(f"{k} {v}" for k, v in sorted(s.wins.items()))
    print(
        f"{args.map}: {s.ticks} ticks, min clearance {s.min_clearance:.3f} m "
        f"(tick {s.worst_tick}), collisions {s.collisions}, stalls {s.stalls}, "
        f"distance {s.distance:.1f} m, wins: {wins}, {s.ticks_per_s:.0f} ticks/s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
