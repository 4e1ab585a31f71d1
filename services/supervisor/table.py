"""The service table: which processes make up a stack, built only from fixed templates.

A ``ServiceSpec`` is a name plus the ``brooks`` subcommand arguments that start it. Nothing that
arrives over the network becomes an argument except a registered behaviour's name, so no command
string from a message is ever executed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

DEFAULT_BEHAVIOURS = ("avoid", "follow", "wander")


@dataclass(frozen=True)
class StackOptions:
    """What ``brooks up`` and ``brooks run`` start; defaults: the avoidance arena, one PeopleBot."""

    map: str = "arena"
    model: str = "peoplebot"
    robots: int = 1
    seed: int = 1
    mode: str = "realtime"  # or "lockstep"
    speed: float = 1.0
    behaviours: tuple[str, ...] = DEFAULT_BEHAVIOURS
    params: dict[str, dict[str, str]] = field(default_factory=dict)  # behaviour -> key -> value
    start: tuple[float, float, float] | None = None  # r0's start pose, m, m, rad
    sonar: str = "cone"
    odom_error: float | None = None  # None: the model's default
    mapper: bool = True
    viewer: bool = True
    viewer_port: int = 8080
    lockstep_timeout: float = 2.0
    pause_at: int = 0  # the sim pauses once this tick is published (brooks run, lock-step)


@dataclass(frozen=True)
class ServiceSpec:
    """One supervised process: ``brooks <args...> <bus flags>``."""

    name: str  # unique in the table, e.g. "avoid" (robot r0) or "avoid.r1"
    kind: str  # sim, behaviour, arbiter, mapper, viewer
    args: tuple[str, ...]
    robot: str = ""
    impl: str = ""  # behaviours: the registered behaviour it runs
    priority: int | None = None  # behaviours: None = the class default


def robot_ids(n: int) -> list[str]:
    return [f"r{i}" for i in range(n)]


def scoped(base: str, robot: str) -> str:
    """Service name of a per-robot service: plain for r0, ``base.rN`` for the others."""
    return base if robot == "r0" else f"{base}.{robot}"


def behaviour_spec(
    impl: str,
    robot: str,
    seed: int,
    params: dict[str, str] | None = None,
    priority: int | None = None,
    name: str | None = None,
) -> ServiceSpec:
    """A behaviour service; its desires appear as ``<ns>/<robot>/desire/<name>``."""
    name = name or impl
    args = ["behaviour", impl, "--name", name, "--robot", robot, "--seed", str(seed)]
    if priority is not None:
        args += ["--priority", str(priority)]
    for key, value in sorted((params or {}).items()):
        args += ["--param", f"{key}={value}"]
    return ServiceSpec(scoped(name, robot), "behaviour", tuple(args), robot, impl, priority)


def build_table(opts: StackOptions) -> list[ServiceSpec]:
    """The stack in start order: simulator, then per robot mapper, behaviours, arbiter; viewer."""
    sim = [
        "sim",
        "--map",
        opts.map,
        "--model",
        opts.model,
        "--robots",
        str(opts.robots),
        "--seed",
        str(opts.seed),
        "--mode",
        opts.mode,
        "--speed",
        repr(opts.speed),
        "--sonar",
        opts.sonar,
        "--lockstep-timeout",
        repr(opts.lockstep_timeout),
    ]
    if opts.start is not None:
        sim += ["--start", ",".join(repr(float(v)) for v in opts.start)]
    if opts.pause_at:
        sim += ["--pause-at", str(opts.pause_at)]
    if opts.odom_error is not None:
        sim += ["--odom-error", repr(opts.odom_error)]
    table = [ServiceSpec("sim", "sim", tuple(sim))]
    for i, robot in enumerate(robot_ids(opts.robots)):
        if opts.mapper:
            # the occupancy grid suits the cone sonar and blurs MobileSim's single ray
            mapper = ("mapper", "--robot", robot) + (("--no-grid",) if opts.sonar == "ray" else ())
            table.append(ServiceSpec(scoped("mapper", robot), "mapper", mapper, robot))
        for j, impl in enumerate(opts.behaviours):
            seed = opts.seed * 1000 + i * 100 + j
            table.append(behaviour_spec(impl, robot, seed, opts.params.get(impl)))
        table.append(
            ServiceSpec(scoped("arbiter", robot), "arbiter", ("arbiter", "--robot", robot), robot)
        )
    if opts.viewer:
        table.append(ServiceSpec("viewer", "viewer", ("viewer", "--port", str(opts.viewer_port))))
    return table


def with_priority(spec: ServiceSpec, priority: int) -> ServiceSpec:
    return replace(spec, priority=priority)
