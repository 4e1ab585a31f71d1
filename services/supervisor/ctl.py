"""``brooks ps | kill | start | restart | swap | down``: talk to a running supervisor."""

from __future__ import annotations

import argparse
import sys

from brooks import bus
from brooks.messages import SupervisorReply, SupervisorRequest


def call(bus_config: bus.BusConfig, req: SupervisorRequest, timeout: float = 30.0):
    """Send one request to ``<ns>/supervisor``; the reply, or None if no supervisor answered."""
    with bus.open_session(bus_config) as session:
        replies = bus.request(
            session, bus_config.keys.supervisor(), req, SupervisorReply, timeout=timeout
        )
    return replies[0] if replies else None


def format_table(reply: SupervisorReply) -> str:
    rows = [("NAME", "KIND", "IMPL", "PID", "STATE", "RESTARTS", "UPTIME")]
    for s in reply.services or []:
        rows.append(
            (
                s.name,
                s.kind,
                s.impl or "-",
                str(s.pid or "-"),
                s.state,
                str(s.restarts),
                f"{s.uptime_s:.0f}s" if s.pid else "-",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
    )


def _run(op: str, argv: list[str], needs_name: bool = False, needs_impl: bool = False) -> int:
    parser = argparse.ArgumentParser(prog=f"brooks {op}")
    if needs_name:
        parser.add_argument("name", help="service name (see brooks ps)")
    if needs_impl:
        parser.add_argument("impl", help="registered behaviour to run instead")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for a reply")
    bus.add_bus_args(parser)
    args = parser.parse_args(argv)
    cfg = bus.bus_from_args(args, parser)
    req = SupervisorRequest(op=op, name=getattr(args, "name", ""), impl=getattr(args, "impl", ""))
    reply = call(cfg, req, args.timeout)
    if reply is None:
        print(
            f"brooks {op}: no supervisor answered on {cfg.keys.supervisor()} "
            f"(is `brooks up` running?)",
            file=sys.stderr,
        )
        return 1
    if not reply.ok:
        print(f"brooks {op}: {reply.message}", file=sys.stderr)
        return 1
    if op == "list":
        print(format_table(reply))
    else:
        print(reply.message)
    return 0


def cli_ps(argv):
    return _run("list", argv)


def cli_kill(argv):
    return _run("kill", argv, needs_name=True)


def cli_start(argv):
    return _run("start", argv, needs_name=True)


def cli_restart(argv):
    return _run("restart", argv, needs_name=True)


def cli_swap(argv):
    return _run("swap", argv, needs_name=True, needs_impl=True)


def cli_down(argv):
    return _run("down", argv)
