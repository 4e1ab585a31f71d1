"""brooks up's pre-start checks (brooks/launch/preflight.py): a web port already listened on
is named with its flag before anything starts; free ports pass."""

from __future__ import annotations

import socket

from brooks.launch.preflight import taken_ports
from brooks.launch.table import StackOptions, build_table


def listening() -> socket.socket:
    """A socket listening on a free loopback port (the caller closes it)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_free_ports_pass():
    opts = StackOptions(viewer_port=free_port(), foxglove=free_port())
    assert taken_ports(opts, build_table(opts)) == ""


def test_a_taken_dashboard_port_is_named_with_its_flag():
    with listening() as busy:
        port = busy.getsockname()[1]
        opts = StackOptions(viewer_port=port)
        line = taken_ports(opts, build_table(opts))
    assert f"port {port} on 127.0.0.1 for the dashboard is not free" in line
    assert "--viewer-port PORT" in line


def test_a_taken_foxglove_port_is_named_with_its_flag():
    with listening() as busy:
        port = busy.getsockname()[1]
        opts = StackOptions(viewer=False, foxglove=port)
        line = taken_ports(opts, build_table(opts))
    assert f"port {port} on 127.0.0.1 for the Foxglove bridge is not free" in line
    assert "--foxglove PORT" in line


def test_only_this_hosts_rows_are_checked():
    """A host that runs only the simulator does not need the dashboard's port."""
    with listening() as busy:
        opts = StackOptions(viewer_port=busy.getsockname()[1])
        sim_only = [s for s in build_table(opts) if s.kind == "sim"]
        assert taken_ports(opts, sim_only) == ""
