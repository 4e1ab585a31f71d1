"""Driving the dashboard in Debian's headless Chromium (Playwright), for tests and benchmarks.

Chromium runs headless with software WebGL (SwiftShader through ANGLE: viser's three.js scene
needs WebGL and there is no GPU) and without background networking, component updates or sync
(which would keep trying to reach Google from a closed network). It is Debian's
``/usr/bin/chromium``; never ``playwright install`` (it downloads a browser).
"""

from __future__ import annotations

import io

import numpy as np

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]

HIDE_NOTICES = """
.mantine-Notifications-root, .mantine-Notification-root { display: none !important; }
"""
"""CSS hiding viser's notifications (the "Software WebGL rendering detected" notice)."""

HIDE_SCENE = """
canvas[data-engine] { display: none !important; }
"""
"""CSS hiding the three.js scene's canvas (react-three-fiber marks it ``data-engine``; the
panel's plots are canvases too and stay): a test of the panel alone spares software WebGL its
frames, which on a loaded 2-core machine otherwise slow every click to seconds. Add it only once
viser counts the page connected (its per-client GUI shows): viser waits for the page's first
camera report, which a page whose scene is hidden before it starts never sends."""


def launch(playwright):
    """A headless Chromium browser (fresh temporary profile)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)


def count_colour(
    png: bytes,
    rgb: tuple[int, int, int],
    tol: int = 40,
    box: tuple[int, int, int, int] | None = None,
) -> int:
    """Pixels of a PNG within ``tol`` (max channel difference) of ``rgb``, inside ``box``
    (left, top, right, bottom) if given."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)
    if box is not None:
        left, top, right, bottom = box
        img = img[top:bottom, left:right]
    diff = np.abs(img - np.asarray(rgb, dtype=np.int16)).max(axis=2)
    return int((diff <= tol).sum())
