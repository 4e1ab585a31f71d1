"""The service table: which processes make up a stack, built only from fixed templates.

A ``ServiceSpec`` is a name plus the ``brooks`` subcommand arguments that start it. Nothing that
arrives over the network becomes an argument except a registered behaviour's name, a robot of the
stack and ``--param KEY=VALUE`` items (each one argv entry, checked by building the behaviour
first), so no command string from a message is ever executed. Names are key chunks of at most
64 characters, so a file named after a service stays in its folder.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace

from brooks.behaviour import behaviour_seed, load_behaviour, make_behaviour, parse_value, registered
from brooks.codec import MAX_NAME
from brooks.keys import check_chunk
from brooks.logs import clip
from brooks.services.sim.options import SimOptions

DEFAULT_BEHAVIOURS = ("avoid", "follow", "wander")
"""The behaviours of a stack (and of the in-process loop) unless told otherwise."""
MAX_PARAMS = 16
"""Most ``--param KEY=VALUE`` pairs one ``brooks start`` may carry."""
MAX_PARAM_VALUE = 200
"""Longest parameter value, characters."""
LAYOUTS = ("per-robot", "fleet")
"""How a stack's per-robot rows run: a process each, or one process per role (fleet mode)."""
LAYOUT_HELP = (
    "per-robot: a process per robot and role; fleet: one process per role serves every "
    "robot (default: per-robot for 1 robot, fleet for more)"
)


@dataclass(frozen=True)
class StackOptions:
    """What ``brooks up`` and ``brooks run`` start; defaults: the avoidance arena, one PeopleBot."""

    map: str = SimOptions.map
    model: str = SimOptions.model
    robots: int = SimOptions.robots
    seed: int = 1  # a stack's default run (the simulator alone defaults to 0)
    mode: str = SimOptions.mode  # "realtime" or "lockstep"
    speed: float = SimOptions.speed
    behaviours: tuple[str, ...] = DEFAULT_BEHAVIOURS
    params: dict[str, dict[str, str]] = field(default_factory=dict)  # behaviour -> key -> value
    start: tuple[float, float, float] | None = None  # r0's start pose, m, m, rad
    sonar: str = SimOptions.sonar
    odom_error: float | None = SimOptions.odom_error  # None: the model's default
    mapper: bool = True
    viewer: bool = True
    viewer_port: int = 8080
    viewer_host: str = "127.0.0.1"  # the dashboard's bind address; beyond loopback it is locked
    lockstep_timeout: float = SimOptions.lockstep_timeout
    pause_at: int = 0  # the sim pauses once this tick is published (brooks run, lock-step)
    record: str = ""  # a recorder row writing this MCAP file (brooks record); "": none
    foxglove: int = 0  # a Foxglove bridge row on this WebSocket port (brooks foxglove); 0: none
    layout: str = "per-robot"  # or "fleet": one process per role serves every robot's row


@dataclass(frozen=True)
class ServiceSpec:
    """One supervised process: ``brooks <args...> <bus flags>``."""

    name: str  # unique in the table, e.g. "avoid" (robot r0) or "avoid.r1"
    kind: str  # sim, behaviour, arbiter, mapper, viewer
    args: tuple[str, ...]
    robot: str = ""
    impl: str = ""  # behaviours: the registered behaviour it runs
    priority: int | None = None  # behaviours: None = the class default
    group: str = ""  # fleet mode: the process serving this row (``fleet_group``); "": its own


def robot_ids(n: int) -> list[str]:
    """The ids of a stack's ``n`` robots: r0, r1, ..."""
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


def check_name(text: str, what: str = "name") -> str:
    """``text`` if it is a safe key chunk of at most ``MAX_NAME`` characters, else ValueError
    (the message is short whatever ``text`` was)."""
    if not isinstance(text, str) or len(text) > MAX_NAME:
        size = len(text) if isinstance(text, str) else 0
        raise ValueError(f"{what} too long ({size} characters, at most {MAX_NAME})")
    return check_chunk(text, what)


def required_behaviours(impls) -> list[str]:
    """Those of ``impls`` whose class says ``required = True`` (the robot stops without them)."""
    return [i for i in impls if getattr(load_behaviour(i), "required", False)]


def arbiter_required(spec: ServiceSpec) -> list[str]:
    """The behaviour names an arbiter spec passes to ``--require`` (none: [])."""
    if spec.kind != "arbiter" or "--require" not in spec.args:
        return []
    return [n for n in spec.args[spec.args.index("--require") + 1].split(",") if n]


def process_name(spec: ServiceSpec) -> str:
    """The name of the liveliness token ``<ns>/alive/<process>`` the spec's process holds:
    sim, viewer, arbiter.<robot>, mapper.<robot>, <behaviour name>.<robot>."""
    if spec.kind == "behaviour":
        return f"{spec.args[spec.args.index('--name') + 1]}.{spec.robot}"
    if spec.kind in ("arbiter", "mapper"):
        return f"{spec.kind}.{spec.robot}"
    return spec.kind


def spec_params(spec: ServiceSpec) -> dict[str, str]:
    """The ``--param KEY=VALUE`` pairs of a behaviour spec."""
    out = {}
    for i, arg in enumerate(spec.args[:-1]):
        if arg == "--param":
            key, _, value = spec.args[i + 1].partition("=")
            out[key] = value
    return out


def with_params(spec: ServiceSpec, params: dict[str, str]) -> ServiceSpec:
    """``spec`` with ``params`` merged over its own (a given key replaces the table's value)."""
    args, i = [], 0
    while i < len(spec.args):
        if spec.args[i] == "--param" and i + 1 < len(spec.args):
            i += 2
            continue
        args.append(spec.args[i])
        i += 1
    for key, value in sorted({**spec_params(spec), **params}.items()):
        args += ["--param", f"{key}={value}"]
    return replace(spec, args=tuple(args))


def parse_params(items: list[str]) -> dict[str, str]:
    """``KEY=VALUE`` items -> dict; ValueError (short message) for anything malformed."""
    out: dict[str, str] = {}
    lines = list(items)
    if len(lines) > MAX_PARAMS:
        raise ValueError(f"{len(lines)} parameters, at most {MAX_PARAMS}")
    for line in lines:
        key, sep, value = line.partition("=")
        if not sep or not key.isidentifier() or len(key) > MAX_NAME or not key.isascii():
            raise ValueError(f"parameter {line[:40]!r}: expected KEY=VALUE, KEY an identifier")
        if len(value) > MAX_PARAM_VALUE or not value.isprintable():
            raise ValueError(
                f"parameter {key}: value must be printable, at most {MAX_PARAM_VALUE} characters"
            )
        out[key] = value
    return out


FLEET_KINDS = ("mapper", "behaviour", "arbiter")
"""The kinds of row a fleet process serves."""


def fleet_group(spec: ServiceSpec) -> str:
    """The fleet process a per-robot row belongs to: ``fleet-<behaviour name>``,
    ``fleet-arbiter`` or ``fleet-mapper``."""
    if spec.kind == "behaviour":
        return f"fleet-{spec.args[spec.args.index('--name') + 1]}"
    return f"fleet-{spec.kind}"


def fleet_args(spec: ServiceSpec) -> tuple[str, ...]:
    """The ``brooks fleet ...`` arguments of the process serving ``spec``'s group: the row's
    own arguments without its robot (and, for a behaviour, its seed, which is per unit). Two
    rows whose ``fleet_args`` differ (a row started with other ``--param``) cannot share."""
    args, i, per_unit = [], 0, ("--robot", "--seed") if spec.kind == "behaviour" else ("--robot",)
    while i < len(spec.args):
        if spec.args[i] in per_unit and i + 1 < len(spec.args):
            i += 2
            continue
        args.append(spec.args[i])
        i += 1
    return ("fleet", *args)


def fleet_unit(spec: ServiceSpec, gen: int, store: str = "") -> dict:
    """The unit (``brooks.fleet``) that serves row ``spec`` in its fleet process; ``gen``
    changes to restart it, ``store``: a mapper's map file."""
    unit: dict = {"robot": spec.robot, "gen": gen}
    if spec.kind == "behaviour" and "--seed" in spec.args:
        unit["seed"] = int(spec.args[spec.args.index("--seed") + 1])
    if store:
        unit["store"] = store
    return unit


def build_table(opts: StackOptions) -> list[ServiceSpec]:
    """The stack in start order: simulator, then per robot mapper, behaviours, arbiter; viewer,
    Foxglove bridge and recorder when asked for.

    Each arbiter gets ``--require`` with the table's behaviours whose class has ``required =
    True``: without one of them live and answering, it commands a stop. In the fleet layout
    the per-robot rows are the same, each marked with the fleet process that serves it."""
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
    required = required_behaviours(opts.behaviours)
    for i, robot in enumerate(robot_ids(opts.robots)):
        if opts.mapper:
            # the occupancy grid suits the cone sonar and blurs MobileSim's single ray
            mapper = ("mapper", "--robot", robot) + (("--no-grid",) if opts.sonar == "ray" else ())
            table.append(ServiceSpec(scoped("mapper", robot), "mapper", mapper, robot))
        for j, impl in enumerate(opts.behaviours):
            seed = behaviour_seed(opts.seed, i, j)
            table.append(behaviour_spec(impl, robot, seed, opts.params.get(impl)))
        arbiter = ("arbiter", "--robot", robot)
        if required:
            arbiter += ("--require", ",".join(required))
        table.append(ServiceSpec(scoped("arbiter", robot), "arbiter", arbiter, robot))
    if opts.layout == "fleet":
        table = [replace(s, group=fleet_group(s)) if s.kind in FLEET_KINDS else s for s in table]
    if opts.viewer:
        viewer = ("viewer", "--port", str(opts.viewer_port))
        if opts.viewer_host != "127.0.0.1":
            viewer += ("--host", opts.viewer_host)
        table.append(ServiceSpec("viewer", "viewer", viewer))
    if opts.foxglove:
        fox = ("foxglove", "--port", str(opts.foxglove))
        table.append(ServiceSpec("foxglove", "foxglove", fox))
    if opts.record:  # --no-clobber: a restarted recorder writes a new file beside the first
        record = ("record", "-o", opts.record, "--no-clobber")
        table.append(ServiceSpec("recorder", "recorder", record))
    return table


def new_behaviour_spec(name: str, robots: list[str]) -> ServiceSpec:
    """The row ``start NAME`` adds for a registered behaviour not in the table: ``IMPL`` runs
    on r0, ``IMPL.rN`` on robot rN, which must be one of ``robots`` (KeyError otherwise)."""
    impl, dot, robot = name.rpartition(".")
    known = registered()
    if not dot or name in known:
        impl, robot = name, "r0"
    elif robot == "r0":
        raise KeyError(f"no service named {name!r} (services of robot r0 have no suffix: {impl!r})")
    if robot not in robots:
        raise KeyError(clip(f"no robot {robot!r} in this stack (robots: {', '.join(robots)})"))
    check_registered(impl)
    spec = behaviour_spec(impl, robot, seed=started_seed(impl))
    if spec.name != name:
        raise KeyError(f"no service named {name!r}")
    return spec


def started_seed(impl: str) -> int:
    """The random seed of a behaviour started into a running stack (``brooks start`` of a new
    row, ``brooks swap``): it has no slot in the table, so it is derived from its name (0-9999),
    the same whenever it is started."""
    return zlib.crc32(impl.encode()) % 10_000


def check_params(spec: ServiceSpec) -> None:
    """Build the behaviour as its runner will (``brooks.behaviour.make_behaviour``,
    configuration only, no I/O): ValueError ("IMPL: bad parameters: ...") if it refuses these
    parameters."""
    args = spec.args
    seed = int(args[args.index("--seed") + 1]) if "--seed" in args else None
    params = {k: parse_value(v) for k, v in spec_params(spec).items()}
    name = args[args.index("--name") + 1]
    try:
        make_behaviour(spec.impl, name=name, priority=spec.priority, params=params, seed=seed)
    except ValueError as exc:
        raise ValueError(clip(str(exc))) from None
    except Exception as exc:  # a class that refuses with another exception refuses all the same
        raise ValueError(clip(f"{spec.impl}: bad parameters: {exc}")) from None


def check_registered(impl: str) -> None:
    """ValueError unless ``impl`` is a registered behaviour (a short message whatever it is)."""
    names = registered()
    if impl not in names:
        shown = clip(impl, 64)
        raise ValueError(
            clip(f"{shown!r} is not a registered behaviour; registered: {', '.join(names)}")
        )


def row_priority(spec: ServiceSpec) -> int:
    """The priority a behaviour row runs at: its own, else its class's default."""
    if spec.priority is not None:
        return spec.priority
    return int(load_behaviour(spec.impl).priority)
