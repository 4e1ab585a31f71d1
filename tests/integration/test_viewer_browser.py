"""The dashboard in a real headless Chromium over a real locked stack (``brooks up`` with the
per-run credentials, its embedded router under access control; the dashboard on loopback, so
its buttons need no secret and act through the viewer's operator session).

Opens the page, waits for the live winner in the behaviour panel and the supervisor's "all
running" line, presses "kill wander" (the supervisor kills the process, the arbiter reports it
dead, the panel shows it and names it among the services not running), pauses and resumes, swaps
follow for cruise through the dropdowns (follow's row then leaves the table), resets the
simulation (the panel shows the reset line and a live winner of the new run, not the old one),
downloads both map files, and checks a screenshot's pixels for the wall, robot and map-point
colours.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import playwright.sync_api as playwright_api  # a dev dependency: never skipped
import pytest
from brooks.viewer import scene
from brooks.viewer.browser import HIDE_NOTICES, count_colour, launch
from PIL import Image

from brooks.mapfile import parse_map
from brooks.procs import free_port
from tests.conftest import UpStack, wait_for

URL = re.compile(r"brooks viewer: (http://\S+)")


def wait_text(page, text: str, timeout_ms: int) -> None:
    """Wait until ``text`` is shown anywhere on the page (an answer shows twice: on the
    section's status line and in a notification, which may still be fading in)."""
    page.wait_for_function("t => document.body.innerText.includes(t)", arg=text, timeout=timeout_ms)


def start_stack(tmp_path) -> tuple[UpStack, str]:
    """``brooks up`` (locked, its own router); returns the stack and the dashboard URL."""
    stack = UpStack(tmp_path, "--seed", "3", viewer_port=free_port())
    path = tmp_path / "logs" / "viewer.log"

    def url():
        m = URL.search(path.read_text(errors="replace")) if path.exists() else None
        return m.group(1) if m else None

    try:
        return stack, wait_for(url, timeout=60, what="the viewer's URL in its log")
    except BaseException:
        stack.close()
        raise


@pytest.mark.timeout(300)
def test_dashboard_shows_stack_kills_behaviour_and_draws(tmp_path):
    stack, url = start_stack(tmp_path)
    try:
        png, saved, image, png_name = drive(stack, url)
        assert stack.proc.poll() is None, stack.log_path.read_text()[-2000:]
    finally:
        stack.close()
    canvas = (0, 0, 950, 900)  # left of the side panel
    walls = count_colour(png, scene.WALL, box=canvas)
    robot = count_colour(png, scene.ROBOT, box=canvas)
    points = count_colour(png, scene.POINTS, box=canvas)
    (tmp_path / "dashboard.png").write_bytes(png)
    assert walls > 500, f"wall pixels {walls}"
    assert robot > 50, f"robot pixels {robot}"
    assert points > 10, f"map point pixels {points}"
    assert len(saved.points) > 0 and png_name.endswith(".png")
    assert image.format == "PNG" and image.width > 100


def drive(stack: UpStack, url: str):
    """The browser's part: (screenshot PNG, the saved .map, the saved PNG image, its name)."""
    with playwright_api.sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(url)
            page.add_style_tag(content=HIDE_NOTICES)
            # the live winner, as the arbiter reports it
            page.wait_for_selector("text=/winner: (avoid|follow|wander)/", timeout=60_000)
            row = page.locator("tr", has_text="wander").first
            assert "alive" in row.inner_text()
            # the supervisor's table, put every 1 s: everything runs
            page.wait_for_selector("text=/services: all \\d+ running/", timeout=30_000)
            # the map grows: at least some points
            page.wait_for_function(
                "() => /map ([1-9][0-9]*) points/.test(document.body.innerText)", timeout=60_000
            )
            # a second browser at the same time sees the same live panel
            other = browser.new_page(viewport={"width": 1000, "height": 700})
            other.goto(url)
            other.wait_for_selector("text=/winner: /", timeout=60_000)
            other.close()
            # both live plots hold data on a finite time axis (uPlot's test hook in viser's
            # client); a value a behaviour did not report is NaN, a gap; some reported value
            # (series 1 of each plot: follow's error_m, avoid's nearest_m) is shown
            lengths = page.evaluate(
                """() => Object.values(window.__viserTestpoints?.uplots ?? {}).map(
                       u => Array.from(u.chart.data[0]).every(Number.isFinite)
                            ? u.chart.data[0].length : -1)"""
            )
            assert len(lengths) == 2 and min(lengths) >= 2, lengths
            page.wait_for_function(
                """() => Object.values(window.__viserTestpoints?.uplots ?? {}).some(
                       u => Array.from(u.chart.data[1]).some(Number.isFinite))""",
                timeout=30_000,
            )
            page.get_by_role("button", name="kill wander").click()
            page.wait_for_function(
                """() => [...document.querySelectorAll('tr')].some(
                       tr => tr.innerText.includes('wander') && tr.innerText.includes('dead'))""",
                timeout=20_000,
            )
            assert "kill wander: ok" in page.inner_text("body")
            page.wait_for_selector(
                "text=/services not running: wander \\(stopped\\)/", timeout=20_000
            )
            # ... and `brooks ps` agrees
            rows = stack.table()
            assert rows["wander"][4] == "stopped", rows
            # pause and resume the simulation from the panel
            page.get_by_role("button", name="pause sim").click()
            page.wait_for_selector("text=/· paused ·/", timeout=10_000)
            page.get_by_role("button", name="resume sim").click()
            page.wait_for_selector("text=/· running ·/", timeout=10_000)
            # swap follow for cruise with the two dropdowns
            page.get_by_label("swap", exact=True).first.click()
            page.get_by_role("option", name="follow", exact=True).click()
            page.get_by_label("for", exact=True).first.click()
            page.get_by_role("option", name="cruise", exact=True).click()
            page.get_by_role("button", name="swap", exact=True).click()
            wait_text(page, "swap follow: ok", 30_000)
            page.wait_for_function(
                """() => [...document.querySelectorAll('tr')].some(
                       tr => tr.innerText.includes('cruise') && tr.innerText.includes('alive'))""",
                timeout=20_000,
            )
            rows = stack.table()
            assert rows["cruise"][4] == "running" and "follow" not in rows, rows
            # follow's service is gone: its row leaves the table (greyed "removed" for 5 s)
            # (a behaviour row reads "follow  60  ..."; the plots' legends "follow error (m)")
            page.wait_for_function(
                """() => ![...document.querySelectorAll('tr')].some(
                       tr => /^follow\\s+\\d+\\s/.test(tr.innerText.trim()))""",
                timeout=30_000,
            )
            # reset the simulation: the clock goes back to tick 0 and runs on from there
            # the clock line reads "t 12.3 s · tick 123"
            ticks_now = "() => Number(/ s · tick (\\d+)/.exec(document.body.innerText)?.[1] ?? -1)"
            page.wait_for_function(f"() => ({ticks_now})() >= 100", timeout=30_000)
            before = page.evaluate(ticks_now)
            page.get_by_role("button", name="reset sim").click()
            wait_text(page, "sim reset: ok tick=0 ", 20_000)
            page.wait_for_function(f"() => ({ticks_now})() < {before} - 50", timeout=10_000)
            # the panel says so: "reset at 20:14:03: new run (epoch 77), tick 0 · 1 reset seen"
            page.wait_for_selector(
                "text=/reset at \\d\\d:\\d\\d:\\d\\d: new run \\(epoch \\d+\\), "
                "tick \\d+ · 1 reset seen/",
                timeout=10_000,
            )
            # ... and the winner shown is the new run's (its tick), not the old run's
            winner_tick = (
                "() => Number(/winner: \\S+ · tick (\\d+)/.exec(document.body.innerText)?.[1]"
                " ?? -1)"
            )
            page.wait_for_function(
                f"() => {{ const k = ({winner_tick})(); return k >= 0 && k < {before} - 50; }}",
                timeout=10_000,
            )
            # both map downloads
            with page.expect_download(timeout=30_000) as dl:
                page.get_by_role("button", name="save map .map").click()
            saved = parse_map(Path(dl.value.path()).read_text(), "saved.map")
            with page.expect_download(timeout=30_000) as dl:
                page.get_by_role("button", name="save map PNG").click()
            image = Image.open(dl.value.path())
            png_name = dl.value.suggested_filename
            page.add_style_tag(content=HIDE_NOTICES)
            time.sleep(2.0)  # a few renders in software GL
            png = page.screenshot()
            notice = page.get_by_text("Software WebGL rendering detected")
            assert notice.count() == 0 or not notice.first.is_visible()
        finally:
            browser.close()
    return png, saved, image, png_name
