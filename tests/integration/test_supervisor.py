"""`brooks up` as a real process with its embedded router; live operations through the CLI.

Lock-step mode: the simulator waits for a command for every tick, so "no tick without a command"
is checked exactly by the tick numbers of the commands, not by timing.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import msgpack
import pytest
from conftest import UpStack, wait_for

from brooks import bus
from brooks.codec import decode, encode
from brooks.launch.supervisor import Supervisor
from brooks.launch.table import ServiceSpec
from brooks.messages import SupervisorReply, SupervisorRequest, Truth
from brooks.procs import free_port

Stack = UpStack


@pytest.fixture
def stack(tmp_path):
    s = Stack(tmp_path, "--mode", "lockstep", "--seed", "3")
    yield s
    s.close()


def cmd_ticks(stack: Stack, collected: list[int]) -> list[int]:
    collected += [m.tick for _, m in stack.cmds.drain()]
    return collected


def assert_contiguous(ticks: list[int]):
    ticks = sorted(set(ticks))
    assert ticks, "no commands at all"
    gaps = [(a, b) for a, b in zip(ticks, ticks[1:], strict=False) if b != a + 1]
    assert not gaps, f"ticks without a command: {gaps[:5]}"


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.timeout(240)
def test_live_operations(stack):
    ticks: list[int] = []
    wait_for(lambda: len(cmd_ticks(stack, ticks)) > 30, 90, what="commands flowing")
    table = stack.table()
    assert {"sim", "mapper", "avoid", "follow", "wander", "arbiter"} <= set(table)
    assert all(row[4] == "running" for row in table.values()), table
    pids = [int(row[3]) for row in table.values()]

    # kill follow: it goes, the others drive on, no tick lacks a command
    assert "follow stopped" in stack.ctl("kill", "follow").stdout
    assert stack.table()["follow"][4] == "stopped"
    stack.status.drain()
    mark = len(cmd_ticks(stack, ticks))
    wait_for(lambda: len(cmd_ticks(stack, ticks)) > mark + 20, 60, what="commands after kill")
    _, last = stack.status.drain()[-1]
    live = {b.name for b in last.behaviours if b.alive}
    assert "follow" not in live and {"avoid", "wander"} <= live

    # start follow again
    stack.ctl("start", "follow")
    wait_for(lambda: stack.table()["follow"][4] == "running", 30, what="follow running")

    # swap wander for cruise, make-before-break: on every tick one of them answered
    stack.status.drain()
    assert "swapped" in stack.ctl("swap", "wander", "cruise").stdout
    table = stack.table()
    assert "cruise" in table and "wander" not in table
    mark = len(cmd_ticks(stack, ticks))
    wait_for(lambda: len(cmd_ticks(stack, ticks)) > mark + 20, 60, what="commands after swap")
    statuses = [s for _, s in stack.status.drain()]
    answered = [{b.name for b in s.behaviours if b.answered} for s in statuses]
    assert answered and all(a & {"wander", "cruise"} for a in answered)
    assert "cruise" in answered[-1]

    # SIGKILL a behaviour: the supervisor restarts it; commands never stop
    victim = int(stack.table()["avoid"][3])
    os.kill(victim, signal.SIGKILL)
    wait_for(lambda: int(stack.table()["avoid"][5]) >= 1, 30, what="avoid restarted")
    mark = len(cmd_ticks(stack, ticks))
    wait_for(lambda: len(cmd_ticks(stack, ticks)) > mark + 20, 60, what="commands after SIGKILL")
    assert_contiguous(ticks)

    # bad requests get a clear error and change nothing
    out = stack.ctl("kill", "nosuch", check=False)
    assert out.returncode == 1 and "no service named" in out.stderr
    out = stack.ctl("swap", "follow", "rm -rf /", check=False)
    assert out.returncode == 1 and "not a registered behaviour" in out.stderr
    # avoid is required (the arbiter is told so): swapping it out would stop the robot
    arbiter = Path(f"/proc/{stack.table()['arbiter'][3]}/cmdline").read_bytes().split(b"\0")
    assert arbiter[arbiter.index(b"--require") + 1] == b"avoid"
    out = stack.ctl("swap", "avoid", "cruise", check=False)
    assert out.returncode == 1 and "required" in out.stderr and "stops" in out.stderr
    assert "avoid" in stack.table() and "cruise" in stack.table()  # cruise: the earlier swap

    # brooks down: everything exits, no orphans
    table = stack.table()
    pids += [int(r[3]) for r in table.values() if r[3] != "-"]
    stack.ctl("down")
    assert stack.proc.wait(60) == 0
    wait_for(lambda: not any(pid_alive(p) for p in pids), 10, what="children gone")


@pytest.mark.timeout(180)
def test_killing_the_arbiter_stops_the_robot(stack):
    ticks: list[int] = []
    wait_for(lambda: len(cmd_ticks(stack, ticks)) > 30, 90, what="commands flowing")
    # the robot is moving before the kill
    wait_for(lambda: any(abs(m.v) > 0.01 for _, m in stack.truth.drain()), 60, what="motion")
    stack.ctl("kill", "arbiter")
    last_cmd = max(cmd_ticks(stack, ticks))
    # watchdog 0.5 s (5 ticks) + ramp at 0.6 m/s^2 from <= 0.75 m/s (13 ticks): stopped by then
    truth: dict[int, Truth] = {}

    def stopped_long_enough():
        truth.update({m.tick: m for _, m in stack.truth.drain()})
        return max(truth, default=0) > last_cmd + 40

    wait_for(stopped_long_enough, 60, what="ticks after the kill")
    late = [t for k, t in truth.items() if k > last_cmd + 20]
    assert late and all(abs(t.v) < 1e-6 and abs(t.w) < 1e-6 for t in late)


@pytest.mark.timeout(120)
def test_sigint_stops_everything(tmp_path):
    s = Stack(tmp_path, "--mode", "realtime")
    try:
        wait_for(lambda: len(s.cmds.drain()) > 0, 90, what="commands flowing")
        pids = [int(r[3]) for r in s.table().values() if r[3] != "-"]
        assert len(pids) == 6
        s.proc.send_signal(signal.SIGINT)
        assert s.proc.wait(60) == 0
        wait_for(lambda: not any(pid_alive(p) for p in pids), 10, what="children gone")
    finally:
        s.close()


def test_bad_arguments_exit_2(tmp_path):
    for args in (
        ["up", "--robots", "0"],
        ["up", "--map", "/nonexistent.map"],
        ["up", "--behaviours", "avoid,nosuch"],
        ["up", "--start", "1,2"],
        ["run", "--ticks", "0"],
        ["run", str(tmp_path / "missing.toml")],
    ):
        out = subprocess.run(
            [sys.executable, "-m", "brooks", *args], capture_output=True, text=True, timeout=60
        )
        assert out.returncode == 2, (args, out.stderr)
        assert "error" in out.stderr


def test_a_taken_web_port_exits_1_before_anything_starts(tmp_path):
    """brooks up --foxglove on a port something listens on: one line naming the port and its
    flag, exit 1, and no service started (not a bridge restarted for ever)."""
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        args = ["up", "--insecure", "--no-viewer", "--port", str(free_port())]
        args += ["--foxglove", str(port), "--log-dir", str(tmp_path / "logs")]
        out = subprocess.run(
            [sys.executable, "-m", "brooks", *args], capture_output=True, text=True, timeout=60
        )
    assert out.returncode == 1, out.stderr
    assert f"port {port} on 127.0.0.1 for the Foxglove bridge is not free" in out.stderr
    assert not list((tmp_path / "logs").glob("*.log")), "a service was started"


# --- issue 9: a supervisor that never falls over a request --------------------------------------


@pytest.fixture
def small_stack(tmp_path):
    """Simulator, wander and arbiter in real time: the cheapest stack a request can hit."""
    s = Stack(tmp_path, "--mode", "realtime", "--behaviours", "wander", "--no-mapper")
    wait_for(lambda: len(s.cmds.drain()) > 0, 90, what="commands flowing")
    yield s
    s.close()


def raw_request(stack: Stack, payload: bytes) -> list[SupervisorReply]:
    """Send raw bytes to <ns>/supervisor; every reply decoded as a SupervisorReply."""
    out = []
    for reply in stack.session.get(stack.keys.supervisor(), payload=payload, timeout=10):
        assert reply.ok is not None, "the supervisor answered with a Zenoh error"
        out.append(decode(reply.ok.payload.to_bytes(), SupervisorReply))
    return out


@pytest.mark.timeout(180)
def test_hostile_requests_are_answered_and_change_nothing(small_stack, tmp_path):
    stack = small_stack
    before = stack.table()
    assert set(before) == {"sim", "wander", "arbiter"}
    hostile = [
        encode(SupervisorRequest(op="start", name="avoid." + "r" * 300)),  # took the stack down
        encode(SupervisorRequest(op="start", name="avoid./../../../../outside")),
        encode(SupervisorRequest(op="start", name="wander.r7")),  # robot r7 does not exist
        encode(SupervisorRequest(op="kill", name="wander/../sim")),
        encode(SupervisorRequest(op="swap", name="wander", impl="a" * 4000)),
        encode(SupervisorRequest(op="start", name="follow", params=["k=v"] * 100)),
        msgpack.packb({"type": "x" * 5000, "op": "list"}),  # the 5,000-character type tag
        msgpack.packb({"type": "SupervisorRequest", "op": ["list"]}),
        msgpack.packb({"type": "SupervisorRequest", "op": "list", "extra": 1}),
        b"\xc1" * 64,
        b"",
        bytes(10_000),  # over the 4,096-byte request limit
    ]
    for payload in hostile:
        replies = raw_request(stack, payload)
        assert len(replies) == 1 and not replies[0].ok, (payload[:60], replies)
        assert len(replies[0].message) <= 200
    assert stack.proc.poll() is None, "the supervisor died"
    after = stack.table()
    assert set(after) == set(before) and all(r[4] == "running" for r in after.values())
    assert [r[3] for r in after.values()] == [r[3] for r in before.values()]  # same pids
    logs = tmp_path / "logs"
    assert sorted(p.name for p in logs.iterdir()) == ["arbiter.log", "sim.log", "wander.log"]
    assert not (logs / "avoid./../../../../outside.log").resolve().exists()
    out = stack.ctl("start", "wander.r7", check=False)
    assert out.returncode == 1 and "no robot 'r7'" in out.stderr
    # brooks ps tells a SIGSTOPped process from a running one
    pid = int(after["wander"][3])
    os.kill(pid, signal.SIGSTOP)
    try:
        assert stack.table()["wander"][4] == "stalled"
    finally:
        os.kill(pid, signal.SIGCONT)
    wait_for(lambda: stack.table()["wander"][4] == "running", 30, what="wander running again")


@pytest.mark.timeout(180)
def test_start_with_params_configures_the_behaviour(small_stack):
    stack = small_stack
    out = stack.ctl("start", "follow", "--param", "setpoint=0.6", "--param", "speed=0.2")
    assert "follow started with setpoint=0.6 speed=0.2" in out.stdout
    row = wait_for(lambda: stack.table().get("follow"), 30, what="follow in the table")
    argv = Path(f"/proc/{row[3]}/cmdline").read_bytes().split(b"\0")
    assert b"setpoint=0.6" in argv and b"speed=0.2" in argv
    wait_for(
        lambda: any(
            "follow" in {b.name for b in m.behaviours if b.alive} for _, m in stack.status.drain()
        ),
        30,
        what="follow live at the arbiter",
    )
    assert stack.table()["follow"][4] == "running"
    # a parameter the class does not take is refused before anything is spawned
    out = stack.ctl("start", "cruise", "--param", "no_such_knob=1", check=False)
    assert out.returncode == 1 and "cruise: bad parameters" in out.stderr
    assert "cruise" not in stack.table()
    out = stack.ctl("start", "follow", "--param", "setpoint=0.7", check=False)
    assert out.returncode == 1 and "kill follow" in out.stderr  # running: kill it first


@pytest.mark.timeout(180)
def test_ps_shows_stalled_and_silent(router, services, tmp_path):
    """An arbiter with no simulator holds no liveliness token (it waits for the world): 3 s after
    its first 10 s it is ``silent``; once a simulator is up it declares it and is ``running``.
    SIGSTOP makes it ``stalled`` at once; SIGCONT ``running`` again."""
    table = [ServiceSpec("arbiter", "arbiter", ("arbiter", "--robot", "r0"), "r0")]
    sup = Supervisor(router.bus, table, tmp_path / "logs")
    with bus.open_session(router.bus) as session:
        runner = threading.Thread(target=sup.run, args=(session,), daemon=True)
        runner.start()
        try:

            def state():
                return {r.name: r for r in sup.table()}["arbiter"]

            wait_for(lambda: state().pid, 30, what="arbiter started")
            silent = wait_for(
                lambda: (lambda r: r if r.state == "silent" else None)(state()),
                60,
                interval=0.1,
                what="arbiter silent",
            )
            assert silent.uptime_s > 13.0  # absent 3 s past its first 10 s
            services.start("sim", "sim", "--map", "arena")
            wait_for(lambda: state().state == "running", 60, what="arbiter live")
            pid = state().pid
            os.kill(pid, signal.SIGSTOP)
            try:
                wait_for(lambda: state().state == "stalled", 2, what="arbiter stalled")
            finally:
                os.kill(pid, signal.SIGCONT)
            wait_for(lambda: state().state == "running", 10, what="arbiter running again")
            assert state().pid == pid and state().restarts == 0
        finally:
            sup.stop.set()
            runner.join(30)


@pytest.mark.timeout(120)
def test_mapper_store_is_new_per_stack_and_kept_on_restart(router, tmp_path):
    """start_all deletes ``<log_dir>/<mapper>.map`` (a new stack is a new map); a restart keeps
    it. Each mapper is told its file with ``--store``."""
    logs = tmp_path / "logs"
    logs.mkdir()
    table = [
        ServiceSpec("mapper", "mapper", ("mapper", "--robot", "r0"), "r0"),
        ServiceSpec("mapper.r1", "mapper", ("mapper", "--robot", "r1"), "r1"),
    ]
    for name in ("mapper", "mapper.r1"):
        (logs / f"{name}.map").write_bytes(b"an old stack's map")
    sup = Supervisor(router.bus, table, logs)
    with bus.open_session(router.bus) as session:
        runner = threading.Thread(target=sup.run, args=(session,), daemon=True)
        runner.start()
        try:
            rows = wait_for(lambda: all(r.pid for r in sup.table()) and sup.table(), 30)
            assert not (logs / "mapper.map").exists() and not (logs / "mapper.r1.map").exists()
            for row in rows:
                argv = Path(f"/proc/{row.pid}/cmdline").read_bytes().decode().split("\0")
                assert argv[argv.index("--store") + 1] == str(logs / f"{row.name}.map")
            (logs / "mapper.map").write_bytes(b"this stack's map")
            reply = sup.handle(SupervisorRequest(op="restart", name="mapper"))
            assert reply.ok, reply.message
            assert (logs / "mapper.map").read_bytes() == b"this stack's map"
        finally:
            sup.stop.set()
            runner.join(30)
