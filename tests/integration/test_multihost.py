"""One stack on three machines: three network namespaces (tests/integration/netns.py), a real
zenohd on host A locked with ``brooks credentials``, and one ``brooks up --connect`` per host
for its own rows: A the mapper and the viewer, B the simulator, C the behaviours and the
arbiter. A lock-step run across them gives the one-host run's truth trace, tick for tick;
``brooks ps`` lists every host's rows; ``brooks kill``/``start`` reach the host that owns the
row. The three-host stack is started once and shared by the checks.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import urllib.error
import urllib.request
import uuid
from pathlib import Path

import pytest
from conftest import CREDENTIALS, UpStack, wait_for

from brooks import bus
from brooks.launch.ready import sim_control
from brooks.messages import Truth
from brooks.procs import free_port
from tests.integration.netns import hosts
from tests.integration.zenohd_proc import Zenohd, zenohd_binary

K = 150
"""Ticks of the truth trace that must match the one-host run's."""
SEED = "7"
STACK = ("--mode", "lockstep", "--seed", SEED, "--map", "arena")
"""The stack options every host (and the one-host run) is given."""
ROWS = {
    "a": {"mapper", "viewer"},
    "b": {"sim"},
    "c": {"avoid", "follow", "wander", "arbiter"},
}
"""Which rows each host runs (by service name)."""
SERVICES = {"a": "mapper,viewer", "b": "sim", "c": "behaviours,arbiter"}


class Trace:
    """r0's truth by tick, of the first run mark (epoch) seen: x, y, theta, as published."""

    def __init__(self):
        self.poses: dict[int, tuple[float, float, float]] = {}
        self.epoch: int | None = None
        self.lock = threading.Lock()
        self.inbox = bus.Inbox(Truth, name="trace", on_message=self._keep)

    def _keep(self, _key, msg: Truth) -> None:
        with self.lock:
            if self.epoch is None:
                self.epoch = msg.epoch
            if msg.epoch == self.epoch:
                self.poses.setdefault(msg.tick, (msg.x, msg.y, msg.theta))

    def first(self, k: int) -> list[tuple[int, tuple[float, float, float]]]:
        """Ticks 1..k (the first step's result onwards) and their poses, those seen."""
        with self.lock:
            return [(t, self.poses[t]) for t in range(1, k + 1) if t in self.poses]

    def has(self, k: int) -> bool:
        """True once every tick 1..k was seen."""
        with self.lock:
            return all(t in self.poses for t in range(1, k + 1))


class ThreeHosts:
    """zenohd and three supervisors in namespaces a, b, c; an operator session from the root
    namespace (through A's root link) with r0's truth trace."""

    def __init__(self, tmp: Path, net):
        self.tmp, self.net = tmp, net
        self.ns = f"t{uuid.uuid4().hex[:8]}"
        self.zenohd = self.session = self.sub = None
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        try:
            self._start()
        except BaseException:
            self.close()  # what did start is stopped: nothing outlives a failed start
            raise

    def _start(self) -> None:
        """Credentials, zenohd in A, the operator session, one ``brooks up`` per host."""
        tmp, net = self.tmp, self.net
        self.port = free_port()
        self.viewer_port = free_port()
        self.creds = str(tmp / "credentials")
        made = subprocess.run(
            [sys.executable, "-m", "brooks", "credentials", self.creds],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert made.returncode == 0, made.stderr + made.stdout
        a = net.addr
        (tmp / "zenohd").mkdir()
        self.zenohd = Zenohd(
            tmp / "zenohd",
            self.port,
            self.ns,
            self.creds,
            host=a["a_root"],
            netns=net.ns["a"],
            listen=[f"tcp/{a[k]}:{self.port}" for k in ("a_root", "a_b", "a_c")],
        )
        self.endpoint = f"tcp/{a['a_root']}:{self.port}"
        self.bus = bus.BusConfig(
            connect=[self.endpoint], namespace=self.ns, credentials=self.creds, role="operator"
        )
        self.session = bus.open_session(self.bus)
        self.trace = Trace()
        self.sub = self.session.declare_subscriber(self.bus.keys.truth("r0"), self.trace.inbox)
        router_addr = {"a": a["a_root"], "b": a["a_b"], "c": a["a_c"]}
        for host in "abc":
            argv = [sys.executable, "-m", "brooks", "up", *STACK, "--namespace", self.ns]
            argv += ["--connect", f"tcp/{router_addr[host]}:{self.port}"]
            argv += ["--credentials", self.creds, "--services", SERVICES[host], "--host", host]
            argv += ["--viewer-port", str(self.viewer_port), "--viewer-host", a["a_root"]]
            argv += ["--log-dir", str(tmp / f"logs-{host}")]
            self.logs[host] = tmp / f"up-{host}.log"
            with open(self.logs[host], "wb") as out:
                self.procs[host] = subprocess.Popen(
                    net.exec(host, argv),
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                )

    def ctl(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        """``brooks ARGS`` from the root namespace, through A's router, as the operator."""
        argv = [sys.executable, "-m", "brooks", *args, "--connect", self.endpoint]
        argv += ["--credentials", self.creds, "--namespace", self.ns]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        if check:
            assert out.returncode == 0, out.stderr + out.stdout
        return out

    def table(self) -> dict[str, dict[str, str]]:
        """``brooks ps`` as name -> its row, column title -> value (NAME, HOST, PID, STATE...)."""
        return ps_rows(self.ctl("ps").stdout)

    def text(self) -> str:
        """Every supervisor's output and the router's log, for a failure message."""
        parts = [
            f"--- up {h} ---\n{p.read_text(errors='replace')[-3000:]}" for h, p in self.logs.items()
        ]
        return "\n".join([*parts, f"--- zenohd ---\n{self.zenohd.log()}"])

    def close(self) -> None:
        """SIGINT every supervisor (they stop their children), then the router."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        if self.sub is not None:
            self.sub.undeclare()
        if self.session is not None:
            self.session.close()
        if self.zenohd is not None:
            self.zenohd.close()


def ps_rows(text: str) -> dict[str, dict[str, str]]:
    """``brooks ps`` output as name -> column title -> value."""
    lines = text.strip().splitlines()
    titles = lines[0].split()
    rows = [dict(zip(titles, line.split(), strict=True)) for line in lines[1:]]
    return {r["NAME"]: r for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The one-host run (``brooks up`` embedding its router, same options): r0's trace."""
    tmp = tmp_path_factory.mktemp("onehost")
    # its credentials named, not left to $BROOKS_CREDENTIALS: a test module that imports
    # tests.conftest runs the conftest again, which points that variable at a new folder
    up = UpStack(tmp, *STACK, "--credentials", str(CREDENTIALS), viewer_port=free_port())
    trace = Trace()
    sub = up.session.declare_subscriber(up.keys.truth("r0"), trace.inbox)
    try:
        wait_for(lambda: trace.has(K), 120, 0.1, f"{K} ticks of the one-host run")
        return trace.first(K)
    finally:
        sub.undeclare()
        up.close()


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    """The three-host stack, run until K ticks then paused (it is lock-step: it would spin)."""
    zenohd_binary()
    tmp = tmp_path_factory.mktemp("threehost")
    with hosts() as net:
        s = ThreeHosts(tmp, net)
        try:
            wait_for(lambda: s.trace.has(K), 120, 0.1, f"{K} ticks across three hosts")
            s.trace_k = s.trace.first(K)
            reply = wait_for(
                lambda: sim_control(s.session, s.bus.keys, "pause", timeout=2.0), 20, 0.2, "pause"
            )
            assert reply.ok, reply
            yield s
        except BaseException:
            print(s.text())
            raise
        finally:
            s.close()


@pytest.mark.timeout(300)
def test_three_hosts_give_the_one_host_truth_trace(reference, stack):
    """Lock-step with the same seed: ticks 1..K of r0's truth are the same x, y, theta to the
    last bit whether the stack runs on one host or on three behind one zenohd."""
    assert len(reference) == K and len(stack.trace_k) == K
    diff = [(r, m) for r, m in zip(reference, stack.trace_k, strict=True) if r != m]
    assert not diff, f"{len(diff)} of {K} ticks differ, first: {diff[:3]}"
    moved = {p for _, p in reference}
    assert len(moved) > 10, "the robot barely moved: the comparison would prove little"


@pytest.mark.timeout(120)
def test_ps_lists_every_hosts_services(stack):
    """``brooks ps`` through A's router merges all three supervisors' rows, each on its host,
    all running; A's dashboard answers from the root namespace."""
    table = stack.table()
    hosts_of = {name: row["HOST"] for name, row in table.items()}
    want = {name: host for host, names in ROWS.items() for name in names}
    assert hosts_of == want, stack.ctl("ps").stdout
    assert all(row["STATE"] == "running" for row in table.values()), stack.ctl("ps").stdout
    url = f"http://{stack.net.addr['a_root']}:{stack.viewer_port}/"
    try:
        status = urllib.request.urlopen(url, timeout=10).status
    except urllib.error.HTTPError as exc:  # locked beyond loopback: an answer all the same
        status = exc.code
    assert 200 <= status < 500, f"dashboard at {url}: HTTP {status}"


def in_state(stack: ThreeHosts, name: str, state: str) -> dict[str, str] | None:
    """``name``'s ``brooks ps`` row once it is in ``state`` (None before)."""
    row = stack.table().get(name)
    return row if row and row["STATE"] == state else None


@pytest.mark.timeout(120)
def test_kill_and_start_reach_the_owning_host(stack):
    """``brooks kill follow`` is carried out by host C's supervisor (follow stops there, no
    other host claims it); ``brooks start follow`` brings it back on C with a new pid."""
    before = stack.table()["follow"]
    assert before["HOST"] == "c" and before["STATE"] == "running"
    out = stack.ctl("kill", "follow")
    assert "follow stopped" in out.stdout, out.stdout + out.stderr
    row = wait_for(lambda: in_state(stack, "follow", "stopped"), 20, 0.5, "follow stopped")
    assert row["HOST"] == "c" and row["PID"] == "-", row
    others = {n: r["STATE"] for n, r in stack.table().items() if n != "follow"}
    assert set(others.values()) == {"running"}, others
    out = stack.ctl("start", "follow")
    assert "follow started" in out.stdout, out.stdout + out.stderr
    row = wait_for(lambda: in_state(stack, "follow", "running"), 20, 0.5, "follow running")
    assert row["HOST"] == "c" and row["PID"] != before["PID"], (before, row)
    lines = stack.ctl("ps").stdout.splitlines()
    assert len([r for r in lines if r.split()[0] == "follow"]) == 1, lines


@pytest.mark.timeout(120)
def test_sim_killed_on_b_is_restarted_and_resumed_by_b(stack):
    """SIGKILL of the simulator on host B: B's supervisor starts it again (RESTARTS 1, still on
    b) and, since every other host's rows hold their tokens, resumes it: r0's truth comes in a
    new epoch and past tick 20."""
    row = stack.table()["sim"]
    assert row["HOST"] == "b", row
    fresh: dict[int, int] = {}  # epoch -> newest tick, of any epoch but the first run's

    def keep(_key, msg: Truth) -> None:
        if msg.epoch != stack.trace.epoch:
            fresh[msg.epoch] = max(msg.tick, fresh.get(msg.epoch, 0))

    sub = stack.session.declare_subscriber(
        stack.bus.keys.truth("r0"), bus.Inbox(Truth, name="fresh", on_message=keep)
    )
    try:
        os.kill(int(row["PID"]), signal.SIGKILL)
        wait_for(lambda: any(t > 20 for t in fresh.values()), 60, 0.2, "a new epoch past tick 20")
        reply = sim_control(stack.session, stack.bus.keys, "pause", timeout=5.0)
        assert reply is not None and reply.ok, reply
    finally:
        sub.undeclare()
    after = wait_for(lambda: in_state(stack, "sim", "running"), 20, 0.5, "sim running")
    assert after["HOST"] == "b" and after["RESTARTS"] == "1" and after["PID"] != row["PID"], after


@pytest.mark.timeout(120)
def test_down_stops_every_host(stack):
    """``brooks down`` reaches every host's supervisor: all three exit 0, children stopped."""
    stack.ctl("down")
    codes = {}
    for host, proc in stack.procs.items():
        try:
            codes[host] = proc.wait(60)
        except subprocess.TimeoutExpired:
            codes[host] = None
    assert codes == {"a": 0, "b": 0, "c": 0}, f"{codes}\n{stack.text()}"
    for host in "abc":
        text = stack.logs[host].read_text(errors="replace")
        assert "all services stopped" in text, f"host {host}:\n{text[-2000:]}"
