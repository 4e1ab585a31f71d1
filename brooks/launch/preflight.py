"""What ``brooks up`` checks and says before its services start: the web ports free, the
router's port taken, and the flags later ``brooks`` commands need to reach the stack."""

from __future__ import annotations

import re
import socket

from brooks import bus
from brooks.keys import DEFAULT_NAMESPACE
from brooks.launch.table import StackOptions
from brooks.logs import clip


def taken_ports(opts: StackOptions, table: list) -> str:
    """One line naming a web port this host's rows would bind but cannot (the dashboard's,
    the Foxglove bridge's), and its flag; "" when all are free. Checked before anything
    starts: a service that cannot bind would only die and be restarted for ever."""
    wanted = {
        "viewer": (opts.viewer_host, opts.viewer_port, "the dashboard", "--viewer-port"),
        "foxglove": ("127.0.0.1", opts.foxglove, "the Foxglove bridge", "--foxglove"),
    }
    for kind in dict.fromkeys(s.kind for s in table):
        if kind not in wanted:
            continue
        host, port, what, flag = wanted[kind]
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((host, port))
            except OSError as exc:
                return (
                    f"port {port} on {host} for {what} is not free ({exc.strerror}); "
                    f"choose another with {flag} PORT"
                )
    return ""


def busy_port_message(port: int, exc: Exception) -> str:
    """One line for a router that could not listen on ``port``: which port, and the flag."""
    if "in use" in str(exc):
        why = "is already in use (another `brooks up`, or zenohd?)"
    else:
        why = f"cannot be listened on ({clip(exc, 120)})"
    return f"brooks up: port {port} on 127.0.0.1 {why}; choose another with --port PORT"


def later_commands_hint(client: bus.BusConfig, port: int | None) -> str:
    """The flags every later ``brooks ps|kill|start|...`` needs to reach this stack ("" when
    the defaults do). ``port``: the embedded router's, None when joining ``client.connect``."""
    need, short = [], []
    if port is None:
        need = [f"--connect {e}" for e in client.connect]
        short = list(need)
    elif port != bus.DEFAULT_PORT:
        need = [f"--connect tcp/127.0.0.1:{port} (or --port {port})"]
        short = [f"--port {port}"]
    if client.namespace != DEFAULT_NAMESPACE:
        need.append(f"--namespace {client.namespace}")
        short.append(f"--namespace {client.namespace}")
    extra = []
    if client.credentials and client.credentials != str(bus.auth.default_dir(client.namespace)):
        extra.append(f"--credentials {client.credentials}")
    if client.tls_root_ca:
        extra.append(f"--tls-root-ca {client.tls_root_ca}")
    need += extra
    short += extra
    if not need:
        return ""
    return (
        f"Other brooks commands need {' '.join(need)} to reach this stack, "
        f"e.g. brooks ps {' '.join(short)}"
    )


def default_host() -> str:
    """The machine's host name as a key chunk (characters outside ``[A-Za-z0-9_.-]`` become
    ``-``), ``local`` if nothing is left."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "-", socket.gethostname())[:64].strip("-")
    return name or "local"
