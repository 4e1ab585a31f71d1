"""The dashboard's lock in a real headless Chromium: a locked ``brooks up`` (credentials, ACL)
whose dashboard binds beyond loopback (``--viewer-host 0.0.0.0``, reached on 127.0.0.1).

Without the operator's secret "pause sim" does nothing on the bus (the simulator's Clock runs on
unpaused) and the page says read-only; a wrong secret is still refused; the right one unlocks
that browser only, and its pause reaches the simulator; a second browser stays locked. Only the
simulator and the dashboard run (``--services sim,viewer``) and the 3D scene is hidden
(``HIDE_SCENE``), to keep the browser work small.
"""

from __future__ import annotations

import re

import playwright.sync_api as playwright_api  # a dev dependency: never skipped
import pytest
from brooks.viewer.browser import HIDE_NOTICES, HIDE_SCENE, launch
from brooks.viewer.gate import LOCKED

from brooks import bus
from brooks.messages import Clock, Reply, SimControl
from brooks.procs import free_port
from tests.conftest import CREDENTIALS, UpStack, wait_for

URL = re.compile(r"brooks viewer: http://[^:/]+:(\d+)/")
REFUSED = f"pause sim: {LOCKED}"
SECRET_FIELD = (
    "xpath=//label[text()='operator secret']"
    "/ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input"
)
"""The secret's input (viser's label names its own id, not the Mantine input's)."""


def viewer_port(stack: UpStack, tmp_path) -> int:
    """The port the dashboard bound, from its log line ``brooks viewer: http://HOST:PORT/``."""
    path = tmp_path / "logs" / "viewer.log"

    def port():
        m = URL.search(path.read_text(errors="replace")) if path.exists() else None
        return m and int(m.group(1))

    return wait_for(port, timeout=60, what="the viewer's URL in its log")


def next_clock(clocks: bus.Inbox) -> Clock:
    """The next Clock the test's subscription receives."""
    return wait_for(lambda: (item := clocks.get(1.0)) and item[1], what="a Clock")


def clock_runs_unpaused(clocks: bus.Inbox, ticks: int = 5) -> Clock:
    """Wait for ``ticks`` more Clock ticks, none of them paused; the last Clock."""
    first = last = next_clock(clocks)
    while last.tick < first.tick + ticks:
        last = next_clock(clocks)
        assert not last.paused, f"paused at tick {last.tick} by a locked click"
    return last


@pytest.mark.timeout(240)
def test_a_dashboard_beyond_loopback_is_read_only_until_the_operator_secret(tmp_path):
    stack = UpStack(
        tmp_path, "--services", "sim,viewer", "--viewer-host", "0.0.0.0", viewer_port=free_port()
    )
    clocks = bus.Inbox(Clock)
    sub = stack.session.declare_subscriber(stack.keys.clock(), clocks)
    try:
        url = f"http://127.0.0.1:{viewer_port(stack, tmp_path)}/"
        _, secret = bus.auth.secret(CREDENTIALS, "operator")
        with playwright_api.sync_playwright() as p:
            browser = launch(p)
            try:
                page = browser.new_page(viewport={"width": 800, "height": 600})
                page.goto(url)
                page.add_style_tag(content=HIDE_NOTICES)
                page.wait_for_selector(f"text={LOCKED}", timeout=60_000)
                page.add_style_tag(content=HIDE_SCENE)  # viser counted it in: camera reported
                page.wait_for_selector("text=/· running ·/", timeout=60_000)
                # no secret: refused, nothing on the bus
                page.get_by_role("button", name="pause sim").click()
                page.wait_for_selector(f"text={REFUSED}", timeout=20_000)
                clocks.drain()
                clock_runs_unpaused(clocks)
                # a wrong secret: still refused
                page.locator(SECRET_FIELD).fill("not-the-secret")
                page.get_by_role("button", name="unlock").click()
                page.wait_for_selector("text=/wrong secret/", timeout=20_000)
                page.get_by_role("button", name="pause sim").click()
                page.wait_for_selector(f"text={REFUSED}", timeout=20_000)
                clocks.drain()
                clock_runs_unpaused(clocks)
                # the right one: this browser's pause reaches the simulator
                page.locator(SECRET_FIELD).fill(secret)
                page.get_by_role("button", name="unlock").click()
                page.wait_for_selector("text=/unlocked for this browser/", timeout=20_000)
                assert secret not in page.inner_text("body")
                field = page.locator(SECRET_FIELD)
                assert field.input_value() == ""  # emptied by the server once read
                masked = "e => getComputedStyle(e).webkitTextSecurity"
                assert field.evaluate(masked) == "disc"
                page.get_by_role("button", name="pause sim").click()
                page.wait_for_selector("text=/sim pause: ok/", timeout=20_000)
                wait_for(lambda: next_clock(clocks).paused, what="a paused Clock")
                # another browser is not unlocked by the first one's secret
                page.close()  # one page rendering at a time on the 2 cores
                other = browser.new_page(viewport={"width": 800, "height": 600})
                other.goto(url)
                other.add_style_tag(content=HIDE_NOTICES)
                other.wait_for_selector(f"text={LOCKED}", timeout=60_000)
                other.add_style_tag(content=HIDE_SCENE)
                other.get_by_role("button", name="resume sim").click()
                other.wait_for_selector(f"text=resume sim: {LOCKED}", timeout=20_000)
            finally:
                browser.close()
        clocks.drain()
        status = bus.request(
            stack.session, stack.keys.sim_control(), SimControl(op="status"), Reply, timeout=5.0
        )
        assert status and "paused=True" in status[0].message, status
        log = (tmp_path / "logs" / "viewer.log").read_text(errors="replace")
        assert "(3 refused so far)" in log and "(1 wrong so far)" in log, log[-3000:]
        assert stack.proc.poll() is None, stack.log_path.read_text()[-2000:]
    finally:
        sub.undeclare()
        stack.close()
