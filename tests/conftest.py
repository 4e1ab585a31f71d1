"""Shared fixtures: a real embedded Zenoh router on a free loopback port, and real services.

``router`` opens a router session in the test process (multicast off); ``services`` starts
``brooks`` subcommands as separate processes connected to it and always tears them down;
``client`` is a Zenoh session for the test itself.
"""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path

import pytest

from brooks import bus
from brooks.messages import Odom
from brooks.procs import Child, free_port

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


def wait_for(predicate, timeout: float = 20.0, interval: float = 0.02, what: str = "condition"):
    """Poll ``predicate`` until it returns a truthy value; fail the test after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def odom_at(tick: int, robot: str = "r0") -> Odom:
    """An Odom of a robot at rest at the origin, for ``tick`` (t = tick * 0.1 s)."""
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
    )
