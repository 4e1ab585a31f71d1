"""The dashboard's map layer in Debian's headless Chromium: the true walls stay visible under a
map of 10,000 and of 150,000 points, and the "true walls" checkbox hides them.

A real ``brooks viewer`` process on a real router; the test process serves the arena's world and
a synthetic map snapshot of robot r0 (tests/integration/synthetic_map.py: points spread along
the walls, a fifth of them scattered into the floor, 24 false diagonal lines), then swaps in the
bigger map the way a mapper's late joiner catches up (a batch past a gap, then the snapshot).
Along every true wall in view, 5 cm apart, a wall-blue pixel must lie within 3 px of where the
wall projects on the screen, while the map's own points cover the wall band around it.
"""

from __future__ import annotations

import io
import math
import re
import time

import numpy as np
import playwright.sync_api as playwright_api  # a dev dependency: never skipped
import pytest
from brooks.viewer import maplayer, scene
from brooks.viewer.browser import HIDE_NOTICES, launch
from PIL import Image

from tests.conftest import wait_for
from tests.integration.synthetic_map import MapServer

URL = re.compile(r"brooks viewer: (http://\S+)")
W, H = 1200, 800
CANVAS_RIGHT = W - 420
"""px: the side panel covers the canvas right of this."""
TOL = 40
"""Max channel difference for a pixel to count as a colour."""


def image(png: bytes) -> np.ndarray:
    """(H, W, 3) int16 pixels."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def near(img: np.ndarray, rgb) -> np.ndarray:
    """Boolean mask of pixels within TOL of ``rgb``."""
    return np.abs(img - np.asarray(rgb, dtype=np.int16)).max(axis=2) <= TOL


def wall_samples(walls: list[float]) -> np.ndarray:
    """(N, 2) screen px of points 5 cm apart along the walls, as the framed camera sees them
    (brooks.viewer.app.place_camera: above scene.view_height's centre, +y up, FOV vertical)."""
    cx, cy, h = scene.view_height(walls)
    f = (H / 2) / ((h - scene.WALL_Z) * math.tan(scene.FOV / 2))  # px per m at the walls
    out = []
    for x1, y1, x2, y2 in np.asarray(walls).reshape(-1, 4):
        n = max(2, int(math.hypot(x2 - x1, y2 - y1) / 0.05))
        for s in np.linspace(0.02, 0.98, n):
            x, y = x1 + s * (x2 - x1), y1 + s * (y2 - y1)
            out.append((W / 2 + (x - cx) * f, H / 2 - (y - cy) * f))
    a = np.asarray(out)
    return a[a[:, 0] < CANVAS_RIGHT]


def seen_share(mask: np.ndarray, samples: np.ndarray, r: int = 3) -> float:
    """Share of ``samples`` with a True pixel of ``mask`` within ``r`` px."""
    hit = 0
    for u, v in samples.round().astype(int):
        hit += bool(mask[max(v - r, 0) : v + r + 1, max(u - r, 0) : u + r + 1].any())
    return hit / len(samples)


def expected_style(xy: list[float], cell: float) -> tuple[float, tuple]:
    """The point size and colour the viewer picks for this map (the same thinning, same rule)."""
    drawn = len(maplayer.Thinner(cell).new(np.asarray(xy, np.float32).reshape(-1, 2)))
    return maplayer.point_style(drawn, 8.0 * 6.0, 0.03)


def shot(page, walls, colour, tmp_path, name, done, timeout=90.0) -> tuple[bytes, float, float]:
    """Screenshots until ``done(walls_seen, points_near)`` or ``timeout`` s (the scene fades in
    and a big chunk takes a while in software WebGL); the last (PNG, walls_seen, points_near):
    the shares of wall samples with wall blue within 3 px and the map's colour within 8 px."""
    deadline = time.monotonic() + timeout
    samples = wall_samples(walls)
    while True:
        png = page.screenshot(timeout=120_000, clip={"x": 0, "y": 0, "width": W, "height": H})
        img = image(png)
        seen = seen_share(near(img, scene.WALL), samples)
        pts = seen_share(near(img, colour), samples, 8)
        if done(seen, pts) or time.monotonic() > deadline:
            (tmp_path / f"{name}.png").write_bytes(png)
            return png, seen, pts
        time.sleep(1.0)


@pytest.mark.timeout(400)
def test_true_walls_stay_visible_under_10k_and_150k_points_and_toggle(
    router, services, client, tmp_path
):
    maps = MapServer(client, router.keys, 10_000)
    try:
        viewer = services.start("viewer", "viewer", "--port", "0")
        url = wait_for(
            lambda: (m := URL.search(viewer.log_text())) and m.group(1),
            timeout=60,
            what="the viewer's URL",
        )
        with playwright_api.sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport={"width": W, "height": H})
            page.goto(url)
            page.add_style_tag(content=HIDE_NOTICES)
            page.wait_for_selector("text=/map 10000 points, 32 lines/", timeout=90_000)
            small = expected_style(maps.xy, maplayer.CELL)
            visible = lambda seen, pts: seen >= 0.9 and pts >= 0.9  # noqa: E731
            _, seen, pts = shot(page, maps.walls, small[1], tmp_path, "map10k", visible)
            assert seen >= 0.9, f"10k: wall blue at {seen:.0%} of the walls"
            assert pts >= 0.9, f"10k: the map's points beside {pts:.0%} of the walls"

            maps.replace(150_000)
            page.wait_for_selector("text=/map 150000 points, 32 lines/", timeout=90_000)
            big = expected_style(maps.xy, maplayer.CELL)
            assert big[0] < small[0] and big[1] != small[1]  # denser: smaller, paler
            png, seen, pts = shot(page, maps.walls, big[1], tmp_path, "map150k", visible)
            assert seen >= 0.9, f"150k: wall blue at {seen:.0%} of the walls"
            assert pts >= 0.9, f"150k: the map's points beside {pts:.0%} of the walls"
            # the learned lines: amber, not the walls' blue, and on the floor too
            lines = near(image(png), maplayer.LINES)[:, :CANVAS_RIGHT].sum()
            assert lines > 300, f"learned-line pixels {lines}"

            page.get_by_label("true walls", exact=True).uncheck()
            hidden = lambda seen, pts: seen <= 0.05 and pts >= 0.9  # noqa: E731
            _, seen, pts = shot(page, maps.walls, big[1], tmp_path, "map150k_nowalls", hidden)
            assert seen <= 0.05, f"walls hidden, yet wall blue at {seen:.0%} of the walls"
            assert pts >= 0.9, f"walls hidden: the map's points beside {pts:.0%} of the walls"
            browser.close()
    finally:
        maps.close()
