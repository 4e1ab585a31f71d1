"""``brooks up``: an embedded Zenoh router (or a given one), then the stack, supervised.

Access control is on by default: ``brooks up`` makes (or reuses) the stack's credentials folder,
locks its embedded router with them and hands them to its children; ``--insecure`` runs open.
Across hosts each host runs ``brooks up --connect ROUTER --services ...`` for its own part of
the same stack (docs/deployment.md).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
from dataclasses import replace
from pathlib import Path

from brooks import bus, node
from brooks.behaviour import registered
from brooks.keys import check_namespace
from brooks.launch.preflight import (
    busy_port_message,
    default_host,
    later_commands_hint,
    taken_ports,
)
from brooks.launch.ready import resume_when_ready
from brooks.launch.record import check_output
from brooks.launch.supervisor import Supervisor
from brooks.launch.table import (
    DEFAULT_BEHAVIOURS,
    LAYOUT_HELP,
    LAYOUTS,
    StackOptions,
    build_table,
    check_name,
    check_params,
    spec_params,
)
from brooks.mapfile import MapError, load_map

log = logging.getLogger("brooks.up")

CONNECT_TIMEOUT_S = 5.0
"""s the supervisor's own session waits for the router (its children keep trying for ever)."""
MAX_ROBOTS = 200
"""Most robots one stack runs."""
PORT = node.number(int, 1, 65535)
"""A TCP port flag: an integer in [1, 65535] (anything else exits 2)."""


def main(
    opts: StackOptions,
    port: int = bus.DEFAULT_PORT,
    connect: list[str] | None = None,
    namespace: str = "brooks",
    log_dir: str | Path = "logs",
    stop=None,
    credentials: str | None = None,
    services: tuple[str, ...] = (),
    host: str = "local",
    tls_root_ca: str | None = None,
) -> int:
    """Run the stack until ``stop`` is set (or SIGINT/SIGTERM, or ``brooks down``).

    ``credentials``: the stack's folder (None: no authentication, no access control);
    ``services``: the kinds or names of this host's rows (empty: all); ``host``: this
    supervisor's name in ``brooks ps``."""
    router = None
    if connect:
        client = bus.BusConfig(
            connect=connect,
            namespace=namespace,
            credentials=credentials,
            role="supervisor",
            tls_root_ca=tls_root_ca,
        )
    else:
        try:
            router = bus.open_session(bus.router_bus(port, namespace, credentials))
        except bus.CredentialsError as exc:
            print(f"brooks up: {exc}", file=sys.stderr, flush=True)
            return 1
        except Exception as exc:  # zenoh.ZError: the port is taken (or not ours to bind)
            print(busy_port_message(port, exc), file=sys.stderr, flush=True)
            return 1
        client = bus.client_bus(port, namespace, credentials, "supervisor")
        log.info("embedded Zenoh router on tcp/127.0.0.1:%d", port)
    stack = build_table(opts)
    table = select_services(stack, services)
    taken = taken_ports(opts, table)
    if taken:
        print(f"brooks up: {taken}", file=sys.stderr, flush=True)
        if router is not None:
            router.close()
        return 1
    sup = Supervisor(client, table, log_dir, host=host, stack=stack)
    if stop is not None:
        threading.Thread(target=lambda: (stop.wait(), sup.stop.set()), daemon=True).start()
    try:
        try:  # a bounded wait, so a missing --connect router is reported, and Ctrl-C works
            session = bus.open_session(replace(client, connect_timeout=CONNECT_TIMEOUT_S))
        except bus.CredentialsError as exc:
            print(f"brooks up: {exc}", file=sys.stderr, flush=True)
            return 1
        except Exception:  # zenoh.ZError: nothing answered there in time
            where = ", ".join(client.connect)
            locked = f" (or it refused the credentials in {credentials})" if credentials else ""
            print(
                f"brooks up: no Zenoh router reachable at {where} within "
                f"{CONNECT_TIMEOUT_S:.0f} s{locked}; start one, or leave out --connect to "
                f"embed one",
                file=sys.stderr,
                flush=True,
            )
            return 1
        hint = later_commands_hint(client, None if connect else port)
        if hint:
            print(hint, flush=True)
        with session:

            def ready(_sup):
                if opts.viewer:
                    print(
                        f"Brooks is up. Dashboard: http://127.0.0.1:{opts.viewer_port}  "
                        f"(logs in {log_dir}/; Ctrl-C to stop)",
                        flush=True,
                    )
                if opts.mode == "lockstep" and any(s.kind == "sim" for s in table):
                    # the host that runs the simulator resumes it once every host's rows are up
                    threading.Thread(
                        target=resume_when_ready,
                        args=(session, client.keys, stack, 120.0, sup.stop),
                        daemon=True,
                    ).start()

            sup.run(session, on_ready=ready)
    finally:
        if router is not None:
            router.close()
    log.info("all services stopped")
    return 0


SERVICE_KINDS = ("sim", "mapper", "behaviour", "arbiter", "viewer", "foxglove", "recorder")
"""What ``--services`` chooses by kind (``behaviours`` also works); a row name chooses itself."""


def select_services(stack: list, chosen: tuple[str, ...]) -> list:
    """This host's rows of ``stack``: those whose kind or name is in ``chosen`` (all when it
    is empty); ValueError for a word that names no kind and no row."""
    if not chosen:
        return list(stack)
    words = {"behaviours" if w == "behaviour" else w for w in chosen}
    names = {s.name for s in stack}
    unknown = sorted(w for w in words if w not in names and w not in (*SERVICE_KINDS, "behaviours"))
    if unknown:
        raise ValueError(
            f"--services: {', '.join(unknown)}: not a kind ({', '.join(SERVICE_KINDS)}) or a "
            f"service of this stack"
        )
    kinds = {("behaviour" if w == "behaviours" else w) for w in words}
    return [s for s in stack if s.kind in kinds or s.name in words]


def stack_credentials(args, parser, embedded: bool) -> str | None:
    """The credentials folder ``brooks up`` uses: None with ``--insecure`` (after a warning);
    else ``--credentials`` or the default, created when this host embeds the router (a
    folder given for a router elsewhere must already hold the stack's secrets)."""
    if args.insecure:
        if args.credentials:
            parser.error("give --credentials or --insecure, not both")
        print(
            "brooks up: --insecure: no authentication and no access control; anyone who "
            "reaches the router can drive the robot",
            file=sys.stderr,
            flush=True,
        )
        return None
    folder = args.credentials or str(bus.auth.default_dir(args.namespace))
    if embedded:
        bus.auth.create(folder, registered())
    elif not bus.auth.has_secret(folder, "supervisor"):
        parser.error(
            f"--credentials {folder}: no stack credentials there; copy the folder the router's "
            f"host made (brooks credentials DIR), or pass --insecure for an open router"
        )
    return folder


def add_stack_args(parser: argparse.ArgumentParser) -> None:
    """Flags shared by ``brooks up`` and ``brooks run``."""
    parser.add_argument(
        "--map",
        default=None,
        help="built-in world (arena, octagon, square) or a .map path (default arena)",
    )
    parser.add_argument("--model", choices=["peoplebot", "p3dx"], default=None)
    parser.add_argument(
        "--robots",
        type=node.number(int, 1, MAX_ROBOTS),
        default=None,
        help="number of robots (default 1)",
    )
    parser.add_argument("--seed", type=int, default=None, help="the run's random seed (default 1)")
    parser.add_argument("--mode", choices=["realtime", "lockstep"], default=None)
    parser.add_argument(
        "--speed", type=node.positive(float), default=None, help="real-time factor (default 1)"
    )
    parser.add_argument(
        "--behaviours", default=None, help=f"comma list (default {','.join(DEFAULT_BEHAVIOURS)})"
    )
    parser.add_argument(
        "--start",
        default=None,
        metavar="X,Y,THETA",
        help="r0's start pose, m, m, rad (default: the map's RobotHome)",
    )
    parser.add_argument("--no-mapper", action="store_true")
    parser.add_argument("--layout", choices=LAYOUTS, default=None, help=LAYOUT_HELP)
    parser.add_argument(
        "--lockstep-timeout",
        type=node.number(float, 0.0, 600.0, open_low=True),
        default=None,
        help="s wall a lock-step tick waits for commands (default 2)",
    )
    parser.add_argument(
        "--record",
        nargs="?",
        const="",
        default=None,
        metavar="FILE.mcap",
        help="record every message of the stack to this MCAP file (brooks record; default "
        "recording.mcap in the log or output folder)",
    )


def record_path(value: str | None, folder: str | Path, parser) -> str:
    """The recorder row's output for ``--record``: "" (no recorder) without the flag, else
    the given file or ``FOLDER/recording.mcap`` (the log or output folder, made here), as an
    absolute path, since the row may start elsewhere. A file the recorder could not write
    exits 2 now rather than at every restart of the row."""
    if value is None:
        return ""
    if not value:
        Path(folder).mkdir(parents=True, exist_ok=True)
    try:
        return str(check_output(value or str(Path(folder) / "recording.mcap")))
    except ValueError as exc:
        parser.error(str(exc).replace("-o ", "--record ", 1))


def options_from_args(args, parser, base: StackOptions | None = None, **extra) -> StackOptions:
    """StackOptions from flags over ``base`` (a scenario's); a bad value, in a flag or in
    ``base``, exits 2 with a message: behaviours must be registered and their parameters
    accepted by their classes (checked by building each behaviour, ``check_params``)."""
    values = dict((base or StackOptions()).__dict__)
    for name in ("map", "model", "robots", "seed", "mode", "speed", "lockstep_timeout"):
        if getattr(args, name) is not None:
            values[name] = getattr(args, name)
    if args.behaviours is not None:
        values["behaviours"] = tuple(b for b in args.behaviours.split(",") if b)
    if args.start is not None:
        try:
            x, y, th = (float(v) for v in args.start.split(","))
        except ValueError:
            parser.error(f"--start {args.start!r}: expected X,Y,THETA (m, m, rad)")
        values["start"] = (x, y, th)
    if args.no_mapper:
        values["mapper"] = False
    values["layout"] = args.layout or ("fleet" if values["robots"] > 1 else values["layout"])
    values.update(extra)
    if not 1 <= values["robots"] <= MAX_ROBOTS:
        parser.error(f"--robots {values['robots']}: expected 1-{MAX_ROBOTS}")
    if not (math.isfinite(values["speed"]) and values["speed"] > 0):
        parser.error(f"--speed {values['speed']}: must be a finite number above 0")
    try:
        load_map(values["map"])
    except MapError as exc:
        parser.error(str(exc))
    known = set(registered())
    for b in values["behaviours"]:
        if b not in known:
            parser.error(f"unknown behaviour {b!r}; registered: {', '.join(sorted(known))}")
    opts = StackOptions(**values)
    for spec in build_table(replace(opts, robots=1)):
        if spec.kind == "behaviour" and spec_params(spec):
            try:
                check_params(spec)
            except ValueError as exc:
                parser.error(str(exc))
    return opts


def cli(argv: list[str]) -> int:
    """``brooks up``: parse and check the flags (exit 2 on a bad one), then run the stack."""
    parser = argparse.ArgumentParser(prog="brooks up", description=__doc__)
    add_stack_args(parser)
    parser.add_argument(
        "--port",
        type=PORT,
        default=bus.DEFAULT_PORT,
        help="port of the embedded router on 127.0.0.1",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="join this router instead of embedding one",
    )
    parser.add_argument("--namespace", default="brooks")
    parser.add_argument("--viewer-port", type=PORT, default=8080)
    parser.add_argument("--no-viewer", action="store_true")
    parser.add_argument("--log-dir", default="logs")
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")
    parser.add_argument(
        "--credentials",
        default=None,
        metavar="DIR",
        help=f"the stack's credentials folder (default ${bus.auth.ENV} or "
        "~/.config/brooks/credentials/NAMESPACE; made if absent when the router is embedded)",
    )
    parser.add_argument(
        "--insecure", action="store_true", help="no authentication, no access control (warned)"
    )
    parser.add_argument(
        "--services",
        default=None,
        metavar="LIST",
        help="run only these rows on this host: kinds (sim, mapper, behaviours, arbiter, viewer) "
        "or service names, comma separated (default all)",
    )
    parser.add_argument(
        "--host",
        type=lambda v: check_name(v, "host name"),
        default=None,
        help="this supervisor's name in brooks ps (default: the machine's host name)",
    )
    parser.add_argument(
        "--viewer-host", default="127.0.0.1", help="address the dashboard binds (default loopback)"
    )
    parser.add_argument(
        "--tls-root-ca",
        default=None,
        metavar="PEM",
        help="trust this CA for a tls/ --connect endpoint (scripts/make-tls.sh makes one)",
    )
    parser.add_argument(
        "--foxglove",
        type=PORT,
        default=0,
        metavar="PORT",
        help="also run the Foxglove bridge (brooks foxglove) with its WebSocket on this port",
    )
    args = parser.parse_args(argv)
    try:
        check_namespace(args.namespace)
    except ValueError as exc:
        parser.error(str(exc))
    opts = options_from_args(
        args,
        parser,
        viewer=not args.no_viewer,
        viewer_port=args.viewer_port,
        viewer_host=args.viewer_host,
        foxglove=args.foxglove,
        record=record_path(args.record, args.log_dir, parser),
    )
    services = tuple(w for w in (args.services or "").split(",") if w)
    try:
        select_services(build_table(opts), services)
    except ValueError as exc:
        parser.error(str(exc))
    credentials = stack_credentials(args, parser, embedded=not args.connect)
    if args.tls_root_ca and not Path(args.tls_root_ca).is_file():
        parser.error(f"--tls-root-ca {args.tls_root_ca}: no such file")
    tls_root_ca = str(Path(args.tls_root_ca).resolve()) if args.tls_root_ca else None
    host = args.host or default_host()
    return node.run(
        args,
        main,
        opts,
        args.port,
        args.connect,
        args.namespace,
        args.log_dir,
        credentials=credentials,
        services=services,
        host=host,
        tls_root_ca=tls_root_ca,
    )


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
