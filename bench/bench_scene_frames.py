"""Frames per second of a dashboard-like viser scene in Debian's headless Chromium (software
WebGL), per scene variant; prints one figure, asserts nothing.

Why the panel's text waits for the scene: viser's client applies a batch of messages at the
start of the next animation frame unless the batch is GUI-only and nothing is queued before it,
and the dashboard sends scene updates (robot pose, sonar) 10 times a second, so a button's
pending line shows only when the next frame is drawn. This measures those frames: a grid, 40
wall lines, a 20,000-point cloud, a robot ring and label moving at 10 Hz, and a markdown line
changing with it; requestAnimationFrame callbacks counted over 8 s.

Usage: .venv/bin/python bench/bench_scene_frames.py VARIANT
VARIANT: default | bare (robot ring only) | bare_small (same, 700x450) | nogrid | nopts |
         nolights | noshadow | noenv | nolights_noenv
"""

import math
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import playwright.sync_api as pw  # noqa: E402
import viser  # noqa: E402
from brooks.viewer.browser import HIDE_NOTICES, launch  # noqa: E402

variant = sys.argv[1] if len(sys.argv) > 1 else "default"
server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
server.gui.configure_theme(control_width="large", show_share_button=False)
sc = server.scene
sc.set_up_direction("+z")
if variant in ("nolights", "nolights_noenv"):
    sc.configure_default_lights(False, False)
if variant in ("noshadow",):
    sc.configure_default_lights(True, False)
if variant in ("noenv", "nolights_noenv"):
    sc.configure_environment_map(None)
if "nogrid" not in variant and "bare" not in variant:
    sc.add_grid("/grid", width=24, height=24, cell_size=1, section_size=5, plane="xy")
walls = np.random.rand(40, 2, 3).astype(np.float32) * 10
walls[..., 2] = 0.05
if "bare" not in variant:
    sc.add_line_segments("/walls", walls, (0, 90, 255), thickness=3.0, thickness_units="screen")
body = sc.add_frame("/r", show_axes=False)
a = np.linspace(0, 2 * math.pi, 25)
ring = np.stack([np.cos(a) * 0.3, np.sin(a) * 0.3, 0 * a], 1)
sc.add_line_segments(
    "/r/b", np.stack([ring[:-1], ring[1:]], 1).astype(np.float32), (255, 120, 0), thickness=0.05
)
if "bare" not in variant:
    sc.add_label("/r/l", "r0", position=(0, 0, 0.1))
pts = np.random.rand(20000, 3).astype(np.float32) * 10
pts[:, 2] = 0
if "nopts" not in variant and "bare" not in variant:
    sc.add_point_cloud("/p", pts, (255, 0, 255), point_size=0.03, point_shape="circle")
md = server.gui.add_markdown("x")
stop = threading.Event()


def loop():
    t = 0
    while not stop.is_set():
        t += 0.1
        body.position = (5 + 3 * math.cos(t), 5 + 3 * math.sin(t), 0.02)
        md.content = f"t {t:.1f}"
        time.sleep(0.1)


threading.Thread(target=loop, daemon=True).start()
with pw.sync_playwright() as p:
    b = launch(p)
    page = b.new_page(
        viewport={"width": 700, "height": 450}
        if "small" in variant
        else {"width": 1400, "height": 900}
    )
    page.goto(f"http://127.0.0.1:{server.get_port()}/")
    page.add_style_tag(content=HIDE_NOTICES)
    page.wait_for_selector("text=/t \\d/", timeout=60000)
    for c in server.get_clients().values():
        c.camera.up_direction = (0, 1, 0)
        c.camera.position = (5, 5 - 1e-3, 18)
        c.camera.look_at = (5, 5, 0)
    time.sleep(3)
    page.evaluate(
        "() => { window.__f = 0;"
        " const f = () => { window.__f++; requestAnimationFrame(f); }; requestAnimationFrame(f); }"
    )
    f0 = page.evaluate("() => window.__f")
    t0 = time.monotonic()
    time.sleep(8)
    f1 = page.evaluate("() => window.__f")
    print(variant, "frames/s", round((f1 - f0) / (time.monotonic() - t0), 2), flush=True)
    b.close()
stop.set()
server.stop()
