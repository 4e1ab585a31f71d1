"""The command line always answers: no stack, a busy port, Ctrl-C, help text, other ports.

Every case runs ``python -m brooks ...`` as a subprocess, against a real Zenoh router where one
is needed (the ``router`` fixture, or a real ``brooks up``).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
import uuid

import pytest
from conftest import wait_for

from brooks.procs import free_port

BROOKS = [sys.executable, "-m", "brooks"]
ANSWER_S = 2.0
"""The promise: a clear answer within this many seconds of the command's own work."""


def brooks(*args: str, timeout: float = 60) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    out = subprocess.run([*BROOKS, *args], capture_output=True, text=True, timeout=timeout)
    return out, time.monotonic() - t0


@pytest.fixture(scope="module")
def startup_s() -> float:
    """Seconds a ``brooks`` process takes to start and exit with nothing to do (the machine's
    share of the time, not the command's); the fastest of three."""
    times = []
    for _ in range(3):
        t0 = time.monotonic()
        subprocess.run([*BROOKS, "ps", "--help"], capture_output=True, timeout=60, check=True)
        times.append(time.monotonic() - t0)
    return min(times)


@pytest.mark.parametrize("args", [["ps"], ["kill", "follow"], ["start", "follow"], ["down"]])
def test_no_stack_answers_within_2_s(args, startup_s):
    port = free_port()  # nothing listens there
    out, took = brooks(*args, "--port", str(port))
    assert out.returncode == 1, out
    assert "no Brooks stack reachable" in out.stderr and str(port) in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    assert took - startup_s < ANSWER_S, f"{args}: {took:.2f} s (start-up {startup_s:.2f} s)"


def test_no_stack_on_the_default_endpoint_answers_too(startup_s):
    """The same with ``--connect`` to a port nothing listens on, the way the old -1 timeout hung."""
    out, took = brooks("ps", "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert out.returncode == 1 and "is `brooks up` running?" in out.stderr
    assert took - startup_s < ANSWER_S


def test_a_router_without_a_supervisor_answers_too(router, startup_s):
    """A router is up (zenohd, another namespace's stack) but nothing serves this namespace."""
    out, took = brooks("ps", *router.bus.to_args())
    assert out.returncode == 1, out
    assert f"no supervisor answered on {router.keys.supervisor()}" in out.stderr
    assert took - startup_s < ANSWER_S


@pytest.mark.timeout(60)
def test_ctrl_c_while_waiting_for_a_reply_exits_130(router):
    """A supervisor that never answers (a queryable holding the query): SIGINT ends the wait."""
    held, arrived = [], threading.Event()

    def hold(query):
        held.append(query)  # never replied: the command waits for its --timeout
        arrived.set()

    queryable = router.session.declare_queryable(router.keys.supervisor(), hold)
    try:
        proc = subprocess.Popen(
            [*BROOKS, "ps", *router.bus.to_args(), "--timeout", "120"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert arrived.wait(30), "the request never arrived"
        time.sleep(0.5)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError("brooks ps ignored Ctrl-C") from None
        took = time.monotonic() - t0
        assert proc.returncode == 130, err
        assert took < ANSWER_S, f"exit {took:.2f} s after SIGINT"
        assert "interrupted" in err and "Traceback" not in err
    finally:
        queryable.undeclare()
        held.clear()


def test_up_on_a_busy_port_says_so_in_one_line(router, tmp_path):
    """The router fixture holds the port, as another ``brooks up`` would."""
    out, _ = brooks(
        "up", "--port", str(router.port), "--no-viewer", "--log-dir", str(tmp_path / "logs")
    )
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert str(router.port) in lines[0] and "--port" in lines[0] and "in use" in lines[0]
    assert not (tmp_path / "logs").exists()  # nothing was started


def test_up_connect_to_no_router_says_so(tmp_path):
    """``brooks up --connect`` to an endpoint nothing listens on: one line, exit 1 (it used
    to wait for ever, deaf to Ctrl-C)."""
    port = free_port()
    out, took = brooks(
        "up", "--connect", f"tcp/127.0.0.1:{port}", "--no-viewer", "--log-dir", str(tmp_path)
    )
    assert out.returncode == 1 and out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"tcp/127.0.0.1:{port}" in lines[0] and "--connect" in lines[0]
    assert took < 30


@pytest.mark.parametrize("cmd", ["ps", "kill", "start", "restart", "swap", "down"])
def test_help_names_the_command(cmd):
    out, _ = brooks(cmd, "--help")
    assert out.returncode == 0 and out.stdout.startswith(f"usage: brooks {cmd} "), out.stdout
    assert "--port" in out.stdout


def test_port_and_connect_together_are_refused():
    out, _ = brooks("ps", "--port", "7500", "--connect", "tcp/127.0.0.1:7500")
    assert out.returncode == 2 and "not both" in out.stderr


@pytest.fixture(scope="module")
def up_other_port(tmp_path_factory):
    """A real ``brooks up`` on a non-default port and namespace (sim, wander, arbiter)."""
    tmp = tmp_path_factory.mktemp("up")
    port, ns = free_port(), f"t{uuid.uuid4().hex[:8]}"
    log = open(tmp / "up.out", "w+")
    proc = subprocess.Popen(
        [
            *BROOKS,
            "up",
            "--port",
            str(port),
            "--namespace",
            ns,
            "--no-viewer",
            "--no-mapper",
            "--behaviours",
            "wander",
            "--log-dir",
            str(tmp / "logs"),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
    )
    try:
        yield proc, port, ns, tmp / "up.out"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()


@pytest.mark.timeout(120)
def test_up_on_another_port_prints_the_flags_later_commands_need(up_other_port):
    proc, port, ns, out_path = up_other_port
    hint = f"--connect tcp/127.0.0.1:{port}"
    wait_for(lambda: hint in out_path.read_text(), 30, what="the --connect hint")
    line = next(ln for ln in out_path.read_text().splitlines() if hint in ln)
    assert f"--port {port}" in line and f"--namespace {ns}" in line
    # the --port shorthand reaches the stack
    ok = wait_for(
        lambda: (lambda o: o if o.returncode == 0 and "running" in o.stdout else None)(
            brooks("ps", "--port", str(port), "--namespace", ns)[0]
        ),
        60,
        interval=0.5,
        what="brooks ps --port",
    )
    assert {"sim", "wander", "arbiter"} <= {r.split()[0] for r in ok.stdout.splitlines()[1:]}
    assert proc.poll() is None


@pytest.mark.timeout(120)
def test_start_nosuch_balanced_quotes(up_other_port):
    proc, port, ns, _ = up_other_port
    wait_for(
        lambda: brooks("ps", "--port", str(port), "--namespace", ns)[0].returncode == 0,
        60,
        interval=0.5,
        what="stack up",
    )
    out, _ = brooks("start", "nosuch", "--port", str(port), "--namespace", ns)
    assert out.returncode == 1
    assert "brooks start: 'nosuch' is not a registered behaviour" in out.stderr, out.stderr
    assert out.stderr.count("'") % 2 == 0, out.stderr
    out, _ = brooks("kill", "nosuch", "--port", str(port), "--namespace", ns)
    assert out.returncode == 1 and "no service named 'nosuch'" in out.stderr
    assert out.stderr.count("'") % 2 == 0, out.stderr
