"""Dashboard benchmarks in headless Chromium; prints figures, asserts nothing.

1. ``traffic``: bytes per second the viewer sends to one browser (websocket frames the page
   receives, counted with Playwright's ``framereceived``) while ``brooks up`` runs.
2. ``bigmap``: a fake stack (bench/fake_stack.py) grows the map fast; at each target size
   (``--targets``) the page's frame rate (requestAnimationFrame callbacks per second), the
   panel's tick text changes and the viewer process's CPU share are sampled, and the largest
   map at which the page still updates at least once a second is reported (issue 14's target:
   200,000 points), with the load average and the commit.
3. ``scene``: no browser: the viewer's own Scene on a browserless viser server is fed the fake
   stack's points in 2000-point batches up to ``--targets``' largest, one render each 0.5 s of
   fake time; prints the points drawn, the chunks and bytes of point data sent and the CPU per
   render, beside the 6 bytes a point every point would cost unthinned (as before issue 15).

Usage: .venv/bin/python bench/bench_viewer.py [traffic|bigmap|scene|all] [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from brooks.viewer.browser import HIDE_NOTICES, launch  # noqa: E402
from fake_stack import FakeStack  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402

from brooks import bus  # noqa: E402
from brooks.procs import Child, free_port  # noqa: E402

URL = re.compile(r"brooks viewer: (http://\S+)")
TICK = re.compile(r"tick\s+(\d+)")
FPS_JS = """() => { window.__frames = 0; window.__ticks = 0; let last = null;
  const f = () => { window.__frames++; requestAnimationFrame(f); }; requestAnimationFrame(f);
  setInterval(() => { const m = document.body.innerText.match(/tick\\s+(\\d+)/);
    if (m && m[1] !== last) { last = m[1]; window.__ticks++; } }, 100); }"""
"""In-page counters: animation frames, and changes of the panel's tick text (polled at 10 Hz)."""


def wait_url(read, timeout=40.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = URL.search(read())
        if m:
            return m.group(1)
        time.sleep(0.1)
    raise SystemExit("viewer did not print its URL")


def open_page(p, url: str, counter: dict, size=(1400, 900)):
    browser = launch(p)
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})

    def on_ws(ws):
        def on_frame(payload):
            counter["bytes"] += len(payload)
            counter["frames"] += 1

        ws.on("framereceived", on_frame)

    page.on("websocket", on_ws)
    page.goto(url)
    page.add_style_tag(content=HIDE_NOTICES)
    page.wait_for_selector("text=/tick/", timeout=180_000)  # software WebGL on a loaded machine
    return browser, page


def traffic(seconds: float, mode: str) -> None:
    tmp = Path(f"/tmp/bench_viewer_{free_port()}")
    port, vport = free_port(), free_port()
    args = [
        "up",
        "--port",
        str(port),
        "--namespace",
        "bench",
        "--viewer-port",
        str(vport),
        "--log-dir",
        str(tmp / "logs"),
        "--mode",
        mode,
    ]
    up = Child("up", args, tmp / "up.log")
    log = tmp / "logs" / "viewer.log"
    try:
        url = wait_url(lambda: log.read_text(errors="replace") if log.exists() else "")
        counter = {"bytes": 0, "frames": 0}
        with sync_playwright() as p:
            browser, page = open_page(p, url, counter)
            time.sleep(3.0)  # skip the initial scene and GUI
            b0, f0, t0 = counter["bytes"], counter["frames"], time.monotonic()
            tick0 = int(TICK.search(page.inner_text("body")).group(1))
            time.sleep(seconds)
            dt = time.monotonic() - t0
            tick1 = int(TICK.search(page.inner_text("body")).group(1))
            bytes_, frames = counter["bytes"] - b0, counter["frames"] - f0
            browser.close()
        print(
            f"traffic ({mode}, {dt:.0f} s, {tick1 - tick0} sim ticks): "
            f"{bytes_ / dt / 1000:.1f} kB/s, {frames / dt:.1f} websocket frames/s "
            f"to one browser"
        )
    finally:
        up.stop()


def measure(page, step_s: float) -> tuple[float, float]:
    """(frames/s, panel tick changes/s) over ``step_s`` s."""
    f0, c0 = page.evaluate("() => [window.__frames, window.__ticks]")
    t0 = time.monotonic()
    time.sleep(step_s)
    f1, c1 = page.evaluate("() => [window.__frames, window.__ticks]")
    dt = time.monotonic() - t0
    return (f1 - f0) / dt, (c1 - c0) / dt


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def provenance() -> str:
    """'load a b c, commit X': the machine's load average and the checkout's commit."""
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = "?"
    return f"load average {load}, commit {commit or '?'}"


def bigmap(
    per_tick: int, targets: list[int], step_s: float, size=(1400, 900), keep_going=False
) -> None:
    port = free_port()
    router = bus.open_session(bus.router_bus(port, "bench"))
    cfg = bus.client_bus(port, "bench")
    stop = threading.Event()
    tmp = Path(f"/tmp/bench_viewer_{port}")
    viewer = Child("viewer", ["viewer", "--port", "0", *cfg.to_args()], tmp / "viewer.log")
    with bus.open_session(cfg) as session:
        fake = FakeStack(session, cfg.keys, rate=10.0, points_per_tick=0)
        threading.Thread(target=fake.run, args=(stop,), daemon=True).start()
        try:
            url = wait_url(viewer.log_text)
            counter = {"bytes": 0, "frames": 0}
            with sync_playwright() as p:
                browser, page = open_page(p, url, counter, size)
                page.evaluate(FPS_JS)
                print(f"bigmap start: {provenance()}", flush=True)
                fps, updates = measure(page, step_s)
                print(f"map       0 points: {fps:5.1f} frames/s, {updates:4.1f} panel updates/s")
                best, failed = 0, False
                for target in targets:
                    fake.points_per_tick = per_tick  # grow the map to the target
                    while len(fake.xy) // 2 < target:
                        time.sleep(0.05)
                    fake.points_per_tick = 0
                    time.sleep(1.0)  # let the last chunks arrive
                    n = len(fake.xy) // 2
                    c0, t0 = cpu_s(viewer.proc.pid), time.monotonic()
                    fps, updates = measure(page, step_s)
                    cpu = (cpu_s(viewer.proc.pid) - c0) / (time.monotonic() - t0)
                    ok = fps >= 1.0 and updates >= 1.0
                    print(
                        f"map {n:>7} points: {fps:5.1f} frames/s, {updates:4.1f} panel "
                        f"updates/s, viewer CPU {cpu:4.0%}, {counter['bytes'] / 1e6:5.2f} MB "
                        f"to the page so far {'ok' if ok else 'TOO SLOW'}",
                        flush=True,
                    )
                    failed = failed or not ok
                    if failed and not keep_going:
                        break
                    if not failed:
                        best = n
                browser.close()
            print(
                f"largest map still updating at >= 1/s: {best} points (tried up to "
                f"{max(targets)}); end: {provenance()}"
            )
        finally:
            stop.set()
            fake.close()
            viewer.stop()
    router.close()


def scene_cost(targets: list[int], per_tick: int) -> None:
    """Server-side cost of the map layer, without a browser (load affects only the CPU figure)."""
    import random

    import viser
    from brooks.viewer.scene import Scene
    from brooks.viewer.state import RobotState, Snapshot

    from brooks.mapfile import load_map
    from brooks.messages import WorldInfo

    lines = load_map("arena").lines
    walls = [c for ln in lines for c in ln]
    rng = random.Random(1)
    world = WorldInfo(name="arena", walls=walls, points=[], robots=["r0"], dt=0.1, mode="x")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = Scene(server)
        r = RobotState("r0")
        print(f"scene start: {provenance()}", flush=True)
        now, cpu, renders = 0.0, 0.0, 0
        for target in sorted(targets):
            while len(r.points) // 2 < target:
                for _ in range(per_tick):  # FakeStack.wall_points: 2 cm spread along the walls
                    x1, y1, x2, y2 = lines[rng.randrange(len(lines))]
                    f = rng.random()
                    r.points += [
                        x1 + f * (x2 - x1) + rng.gauss(0, 0.02),
                        y1 + f * (y2 - y1) + rng.gauss(0, 0.02),
                    ]
                r.n_points = len(r.points)
                now += 0.5
                c0 = time.process_time()
                scene.update(Snapshot(world, None, {"r0": r}, renders), now=now)
                cpu += time.process_time() - c0
                renders += 1
            n = len(r.points) // 2
            print(
                f"map {n:>7} points: {scene.map.drawn():>6} drawn in "
                f"{len(scene.map.maps['r0'].chunks)} nodes, {scene.chunks_sent} chunks sent, "
                f"{scene.map.bytes_sent / 1e6:.2f} MB of points sent (unthinned: "
                f"{6 * n / 1e6:.2f} MB), {1000 * cpu / renders:.1f} ms CPU per render",
                flush=True,
            )
        print(f"scene end: {provenance()}")
    finally:
        server.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", default="all", choices=["traffic", "bigmap", "scene", "all"])
    ap.add_argument("--seconds", type=float, default=20.0, help="traffic run length, s")
    ap.add_argument("--mode", default="realtime", choices=["realtime", "lockstep"])
    ap.add_argument("--per-tick", type=int, default=2000, help="bigmap: points per fake tick")
    ap.add_argument(
        "--targets",
        default="10000,50000,100000,150000,200000,300000,400000",
        help="bigmap: map sizes (points) to measure at, comma-separated, ascending",
    )
    ap.add_argument(
        "--keep-going", action="store_true", help="bigmap: measure every target past a slow one"
    )
    ap.add_argument("--step", type=float, default=4.0, help="bigmap: s per measurement")
    ap.add_argument("--size", default="1400x900", help="browser viewport, WxH px")
    args = ap.parse_args(argv)
    if args.what in ("traffic", "all"):
        traffic(args.seconds, args.mode)
    try:
        targets = sorted(int(v) for v in args.targets.split(","))
    except ValueError:
        ap.error(f"--targets: not a list of whole numbers: {args.targets!r}")
    if args.what == "scene":
        scene_cost(targets, args.per_tick)
    if args.what in ("bigmap", "all"):
        w, h = (int(v) for v in args.size.split("x"))
        bigmap(args.per_tick, targets, args.step, (w, h), args.keep_going)
    return 0


if __name__ == "__main__":
    sys.exit(main())
