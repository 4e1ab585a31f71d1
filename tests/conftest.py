"""Shared fixtures: a real embedded Zenoh router on a free loopback port, and real services.

``router`` opens a router session in the test process (multicast off); ``services`` starts
``brooks`` subcommands as separate processes connected to it and always tears them down;
``client`` is a Zenoh session for the test itself.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

from brooks import bus
from brooks.behaviour import registered
from brooks.messages import ArbiterStatus, BehaviourStatus, Clock, Command, Odom, Truth
from brooks.procs import Child, free_port

CREDENTIALS = Path(
    os.environ.get("BROOKS_TEST_CREDENTIALS") or tempfile.mkdtemp(prefix="brooks-credentials-")
)
"""The credentials folder of every ``brooks up`` a test starts (``BROOKS_CREDENTIALS`` points
here for the whole run, so tests never write into ``~/.config``); test sessions that join such
a stack log in as the operator (``operator_bus``)."""
if not os.environ.get("BROOKS_TEST_CREDENTIALS"):  # once, though tests import this file twice
    bus.auth.create(CREDENTIALS, registered())  # (as ``conftest`` and ``tests.conftest``)
    atexit.register(shutil.rmtree, CREDENTIALS, True)
    os.environ["BROOKS_TEST_CREDENTIALS"] = str(CREDENTIALS)
os.environ[bus.auth.ENV] = str(CREDENTIALS)


def operator_bus(port: int, namespace: str) -> bus.BusConfig:
    """A client of a locked ``brooks up`` on 127.0.0.1:port, logged in as the operator."""
    return bus.client_bus(port, namespace, str(CREDENTIALS), "operator")


CORPUS = Path(__file__).resolve().parents[2] / "shared" / "maps"
"""The external MobileSim map corpus (GPL data, read in place): ``../shared/maps`` beside the
clone. A user's clone has none; CI has it."""


def corpus_map(name: str) -> Path:
    """The path of a corpus map. Missing: the test skips and names the folder, except under
    ``CI=true``, where a missing corpus fails the run."""
    path = CORPUS / name
    if not path.is_file():
        why = (
            f"needs the MobileSim map corpus: {path} is missing (put shared/maps beside the clone)"
        )
        if os.environ.get("CI") == "true":
            pytest.fail(why)
        pytest.skip(why)
    return path


class Router:
    def __init__(self):
        self.port = free_port()
        self.namespace = f"t{uuid.uuid4().hex[:8]}"
        self.session = bus.open_session(bus.router_bus(self.port, self.namespace))

    @property
    def bus(self) -> bus.BusConfig:
        """Client config for this router, with a namespace unique to the test."""
        return bus.client_bus(self.port, self.namespace)

    @property
    def keys(self):
        return self.bus.keys


@pytest.fixture
def router():
    r = Router()
    yield r
    r.session.close()


@pytest.fixture
def client(router):
    with bus.open_session(router.bus) as session:
        yield session


class Services:
    """Start ``brooks CMD ARGS`` processes on the test's router; stop all at teardown."""

    def __init__(self, router: Router, tmp_path):
        self.router = router
        self.tmp_path = tmp_path
        self.children: list[Child] = []

    def start(self, name: str, *args: str) -> Child:
        argv = [*args, *self.router.bus.to_args()]
        child = Child(name, argv, self.tmp_path / f"{name}-{len(self.children)}.log")
        self.children.append(child)
        return child

    def stop_all(self):
        for child in reversed(self.children):
            child.stop()

    def logs(self) -> str:
        return "\n".join(f"--- {c.name} ---\n{c.log_text()[-4000:]}" for c in self.children)


@pytest.fixture
def services(router, tmp_path, request):
    s = Services(router, tmp_path)
    yield s
    s.stop_all()
    report = getattr(request.node, "rep_call", None)
    if report is not None and report.failed:
        print(s.logs())  # pytest shows it under the failing test


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


class UpStack:
    """`brooks up` as a real process (free port, private namespace, logs in ``tmp_path``), a
    Zenoh session of the test's own on its router, and inboxes of r0's commands, arbiter status
    and ground truth. ``viewer_port`` None: no dashboard."""

    def __init__(self, tmp_path, *args: str, viewer_port: int | None = None):
        self.port = free_port()
        self.ns = f"t{uuid.uuid4().hex[:8]}"
        self.log_path = tmp_path / "up.log"
        self.log = open(self.log_path, "wb")
        viewer = ["--no-viewer"] if viewer_port is None else ["--viewer-port", str(viewer_port)]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "brooks", "up", "--port", str(self.port), "--namespace"]
            + [self.ns, *viewer, "--log-dir", str(tmp_path / "logs"), *args],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        if "--insecure" in args:  # an open router refuses a client that offers credentials
            self.bus = bus.client_bus(self.port, self.ns)
        else:
            self.bus = operator_bus(self.port, self.ns)
        self.keys = self.bus.keys
        self.session = bus.open_session(self.bus)
        self.cmds = bus.Inbox(Command)
        self.status = bus.Inbox(ArbiterStatus)
        self.truth = bus.Inbox(Truth)
        self.subs = [
            self.session.declare_subscriber(self.keys.cmd("r0"), self.cmds),
            self.session.declare_subscriber(self.keys.arbiter_status("r0"), self.status),
            self.session.declare_subscriber(self.keys.truth("r0"), self.truth),
        ]

    def ctl(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        """``brooks ARGS`` against this stack; with ``check`` it must exit 0."""
        out = subprocess.run(
            [sys.executable, "-m", "brooks", *args, *self.bus.to_args()],
            capture_output=True,
            text=True,
            timeout=60,
        )
        if check:
            assert out.returncode == 0, out.stderr + out.stdout
        return out

    def table(self) -> dict[str, list[str]]:
        """``brooks ps`` as name -> the row's columns."""
        rows = self.ctl("ps").stdout.strip().splitlines()[1:]
        return {r.split()[0]: r.split() for r in rows}

    def close(self):
        for s in self.subs:
            s.undeclare()
        self.session.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.log.close()


def wait_for(predicate, timeout: float = 20.0, interval: float = 0.02, what: str = "condition"):
    """Poll ``predicate`` until it returns a truthy value; fail the test after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def odom_at(tick: int, robot: str = "r0", epoch: int = 0) -> Odom:
    """An Odom of a robot at rest at the origin, for ``tick`` (t = tick * 0.1 s) of ``epoch``."""
    return Odom(
        robot=robot,
        tick=tick,
        t=tick * 0.1,
        x=0.0,
        y=0.0,
        theta=0.0,
        v=0.0,
        w=0.0,
        left_ticks=0,
        right_ticks=0,
        stall=False,
        epoch=epoch,
    )


def truth_at(
    tick: int, robot: str = "r0", epoch: int = 0, x: float = 0.0, clearance: float = 1.0
) -> Truth:
    """A Truth of a robot at rest at (x, 0), for ``tick`` (t = tick * 0.1 s) of ``epoch``."""
    return Truth(
        robot=robot,
        tick=tick,
        t=tick * 0.1,
        x=x,
        y=0.0,
        theta=0.0,
        v=0.0,
        w=0.0,
        clearance=clearance,
        collided=False,
        epoch=epoch,
    )


def clock_at(tick: int, epoch: int = 0) -> Clock:
    """A real-time, running Clock for ``tick`` of ``epoch``."""
    return Clock(tick=tick, t=tick * 0.1, mode="realtime", speed=1.0, paused=False, epoch=epoch)


def status_at(tick: int, names, epoch: int = 0, winner: str = "", v: float = 0.2) -> ArbiterStatus:
    """r0's ArbiterStatus for ``tick``: a live, answering, active row per ``(name, priority)``
    in ``names``, and a command of ``v`` m/s."""
    rows = [
        BehaviourStatus(
            name=n, priority=p, state="S", alive=True, answered=True, active=True, suppressed=False
        )
        for n, p in names
    ]
    cmd = Command(robot="r0", tick=tick, t=tick * 0.1, v=v, epoch=epoch)
    return ArbiterStatus(
        robot="r0", tick=tick, t=tick * 0.1, winner=winner, behaviours=rows, cmd=cmd, epoch=epoch
    )
