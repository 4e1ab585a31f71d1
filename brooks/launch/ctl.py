"""``brooks ps | kill | start | restart | swap | down``: talk to a running supervisor.

Every command answers: with no router it says so after ``CONNECT_TIMEOUT_S`` and exits 1; the
request runs on a worker thread, so Ctrl-C ends the wait at once (exit 130) even while Zenoh is
blocked inside a connect or a query.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from dataclasses import replace

from brooks import bus, node
from brooks.launch.table import MAX_PARAMS, parse_params
from brooks.logs import clip
from brooks.messages import SupervisorReply, SupervisorRequest
from brooks.messages.admin import best_reply

CONNECT_TIMEOUT_S = 1.0
"""s to reach the router before saying that no stack is running."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), as a shell reports it."""


class NoRouter(Exception):
    """No Zenoh router answered at the configured endpoints."""


def call(
    bus_config: bus.BusConfig,
    req: SupervisorRequest,
    timeout: float = 30.0,
    fallback: bool = False,
):
    """Send one request to every host's supervisor (``<ns>/supervisor/*``); the reply that
    counts (``list``: every host's rows in one reply), or None if no supervisor answered.

    Raises NoRouter if the router cannot be reached within ``bus_config.connect_timeout``.
    ``fallback``: credentials found by default, not asked for; if the router refuses them,
    try once without (an ``--insecure`` stack, while a locked one's folder lies around)."""
    if not bus.listening(bus_config.connect):
        raise NoRouter("nothing listens there")
    try:
        session = bus.open_session(bus_config)
    except bus.CredentialsError:
        raise
    except Exception as exc:  # zenoh.ZError: nothing answered in time, or credentials refused
        if not (fallback and bus_config.credentials):
            raise NoRouter(str(exc)) from None
        try:
            session = bus.open_session(replace(bus_config, credentials=None))
        except Exception:
            raise NoRouter(str(exc)) from None
    with session:
        replies = bus.request(
            session, bus_config.keys.supervisor(), req, SupervisorReply, timeout=timeout
        )
    if req.op == "list" and replies:
        return merge_tables(replies)
    return best_reply(replies)


def merge_tables(replies: list[SupervisorReply]) -> SupervisorReply:
    """One ``list`` reply with every host's rows, hosts in name order."""
    rows = [s for r in sorted(replies, key=lambda r: r.host) for s in (r.services or [])]
    ok = all(r.ok for r in replies)
    message = "; ".join(f"{r.host}: {r.message}" for r in replies if not r.ok)
    return SupervisorReply(ok=ok or bool(rows), message=message, services=rows)


def call_interruptibly(
    bus_config: bus.BusConfig, req: SupervisorRequest, timeout: float, fallback: bool = False
):
    """``call`` on a worker thread; the main thread waits, so SIGINT stays deliverable.

    Returns ``("reply", reply_or_None)`` or ``("norouter", reason)``; KeyboardInterrupt
    propagates from the wait."""
    out: list = []

    def work():
        try:
            out.append(("reply", call(bus_config, req, timeout, fallback)))
        except NoRouter as exc:
            out.append(("norouter", str(exc)))
        except bus.CredentialsError as exc:
            out.append(("error", str(exc)))
        except Exception as exc:  # zenoh errors mid-request
            out.append(("error", str(exc)))

    worker = threading.Thread(target=work, name="brooks-ctl", daemon=True)
    worker.start()
    # (connect + query + closing the session) at most; the wait is interruptible by Ctrl-C
    worker.join((bus_config.connect_timeout or 0) + timeout + 5.0)
    return out[0] if out else ("error", "no answer from the Zenoh session")


def format_table(reply: SupervisorReply) -> str:
    """The ``brooks ps`` table of a ``list`` reply: one aligned row per service."""
    rows = [("NAME", "KIND", "IMPL", "PID", "STATE", "RESTARTS", "UPTIME", "HOST")]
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
                s.host or "-",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
    )


def _parser(command: str, needs_name: bool, needs_impl: bool) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"brooks {command}")
    if needs_name:
        parser.add_argument("name", help="service name (see brooks ps)")
    if needs_impl:
        parser.add_argument("impl", help="registered behaviour to run instead")
    if command == "start":
        parser.add_argument(
            "--param",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help=f"behaviour constructor argument (repeatable, at most {MAX_PARAMS})",
        )
    parser.add_argument(
        "--timeout", type=node.positive(float), default=30.0, help="seconds to wait for a reply"
    )
    parser.add_argument(
        "--port",
        type=node.number(int, 1, 65535),
        default=None,
        help="shorthand for --connect tcp/127.0.0.1:PORT (the port `brooks up --port` used)",
    )
    bus.add_bus_args(parser, "operator")
    return parser


def _run(
    op: str, argv: list[str], command: str, needs_name: bool = False, needs_impl: bool = False
) -> int:
    parser = _parser(command, needs_name, needs_impl)
    args = parser.parse_args(argv)
    if args.port is not None:
        if args.connect:
            parser.error("give --port or --connect, not both")
        args.connect = [f"tcp/127.0.0.1:{args.port}"]
    cfg = bus.bus_from_args(args, parser)
    cfg.connect_timeout = CONNECT_TIMEOUT_S
    fallback = bus.default_credentials(cfg, "operator")

    params = list(getattr(args, "param", None) or [])
    try:
        parse_params(params)
    except ValueError as exc:
        parser.error(str(exc))
    req = SupervisorRequest(
        op=op, name=getattr(args, "name", ""), impl=getattr(args, "impl", ""), params=params
    )
    try:
        kind, value = call_interruptibly(cfg, req, args.timeout, fallback)
    except KeyboardInterrupt:
        print(f"brooks {command}: interrupted", file=sys.stderr, flush=True)
        os._exit(EXIT_INTERRUPTED)  # a Zenoh thread may still be blocked: do not wait for it
    where = ", ".join(cfg.connect) or "(no endpoint)"
    if kind == "norouter":
        print(
            f"brooks {command}: no Brooks stack reachable at {where} "
            f"(is `brooks up` running? if it used --port N, add --port N here; if it runs with "
            f"credentials other than {cfg.credentials or 'none'}, add --credentials DIR)",
            file=sys.stderr,
        )
        return 1
    if kind == "error":
        print(f"brooks {command}: {clip(value)}", file=sys.stderr)
        return 1
    reply = value
    if reply is None:
        print(
            f"brooks {command}: no supervisor answered on {cfg.keys.supervisor()} at {where} "
            f"(is `brooks up` running, with this --namespace?)",
            file=sys.stderr,
        )
        return 1
    if not reply.ok:
        print(f"brooks {command}: {reply.message}", file=sys.stderr)
        return 1
    if op == "list":
        print(format_table(reply))
    else:
        print(reply.message)
    return 0


def cli_ps(argv):
    """``brooks ps``: print the supervisor's service table."""
    return _run("list", argv, "ps")


def cli_kill(argv):
    """``brooks kill NAME``: stop a service (it stays stopped)."""
    return _run("kill", argv, "kill", needs_name=True)


def cli_start(argv):
    """``brooks start NAME [--param KEY=VALUE ...]``: start a stopped or new behaviour."""
    return _run("start", argv, "start", needs_name=True)


def cli_restart(argv):
    """``brooks restart NAME``: stop a service and start it again."""
    return _run("restart", argv, "restart", needs_name=True)


def cli_swap(argv):
    """``brooks swap OLD NEW``: make-before-break replacement of a running behaviour."""
    return _run("swap", argv, "swap", needs_name=True, needs_impl=True)


def cli_down(argv):
    """``brooks down``: stop the whole stack."""
    return _run("down", argv, "down")
