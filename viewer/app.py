"""``brooks viewer``: the viser web dashboard of a running Brooks stack.

Joins at any time: it subscribes to the stack's topics, asks the simulator for the world and the
mapper for the map so far, then redraws at most ``--rate`` Hz whatever the sim's speed. It only
listens and asks; it never holds a controller token, so the lock-step simulator never waits on it.

Its buttons (sim pause/resume/reset, behaviour kill/start/restart/swap) ask on a second session
logged in as the operator when the credentials folder holds ``operator.secret`` (the viewer's
own role may not). Bound beyond loopback (``--host`` other than 127.0.0.1, localhost, ::1) the
page is read-only until a browser's user types the operator's secret (``brooks.viewer.gate``).
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from dataclasses import dataclass

import viser
from brooks.viewer.actions import Actions, operator_session
from brooks.viewer.feed import ViewerNode
from brooks.viewer.gate import Gate, beyond_loopback
from brooks.viewer.panel import Panel
from brooks.viewer.scene import FOLLOW_HEIGHT, FOV, Scene
from brooks.viewer.state import StackState

from brooks import bus, node

log = logging.getLogger("brooks.viewer")

PANEL_REFRESH = 0.5
"""s (wall): the panel is redrawn at least this often, with nothing new, so the ages it shows
("stale 3.2 s") and the removed rows' countdown move on while the stack is silent."""


@dataclass
class ViewerOptions:
    """The dashboard's settings (the cli's flags)."""

    host: str = "127.0.0.1"
    port: int = 8080  # 0 = any free port; viser silently moves on from a busy one
    rate: float = 10.0  # Hz, scene and panel updates sent to browsers
    follow_rate: float = 5.0  # Hz, camera moves while following a robot
    point_size: float = 0.03  # m, largest map point size (denser maps draw smaller)


def place_camera(client: viser.ClientHandle, scene: Scene, follow: tuple | None = None) -> None:
    """Camera above the scene looking straight down, +y up on screen (up set first)."""
    if follow is None:
        x, y, h = scene.camera_target()
    else:
        x, y, h = follow[0], follow[1], FOLLOW_HEIGHT
    cam = client.camera
    cam.up_direction = (0.0, 1.0, 0.0)
    cam.fov = FOV
    cam.position = (x, y - 1e-3, h)
    cam.look_at = (x, y, 0.0)


class Viewer:
    """The dashboard: viser server, its Zenoh node, scene and panel, driven by ``run``."""

    def __init__(self, session, bus_cfg: bus.BusConfig, options: ViewerOptions):
        self.options = options
        self.state = StackState()
        self.node = ViewerNode(session, bus_cfg.keys, self.state)
        self.server = viser.ViserServer(host=options.host, port=options.port, verbose=False)
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        self.scene = Scene(self.server, options.point_size)
        self.operator = operator_session(bus_cfg)  # None: the buttons use the viewer's session
        actions = Actions(self.operator or session, bus_cfg.keys)
        self.gate = make_gate(bus_cfg, options.host)
        self.panel = Panel(self.server, self.scene, actions, self.state, self.gate)
        self._framed = False
        self.render_failures = 0
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self.panel.client_left)

    def _connected(self, client: viser.ClientHandle) -> None:
        """A new browser (viser calls this on its first camera report): its own lock controls
        if locked, then its camera over the world."""
        log.info("browser connected: client %d", client.client_id)
        self.panel.client_connected(client)
        place_camera(client, self.scene)

    @property
    def url(self) -> str:
        """Where browsers reach the dashboard (the port viser actually bound)."""
        return f"http://{self.options.host}:{self.server.get_port()}/"

    def frame_world(self) -> None:
        """Once the walls are known: point every camera (and new ones) at the whole world."""
        x, y, h = self.scene.camera_target()
        cam = self.server.initial_camera
        cam.up = (0.0, 1.0, 0.0)
        cam.fov = FOV
        cam.position = (x, y - 1e-3, h)
        cam.look_at = (x, y, 0.0)
        for client in self.server.get_clients().values():
            place_camera(client, self.scene)
        self._framed = True

    def run(self, stop: threading.Event) -> None:
        """Render loop on this thread; the Zenoh node's worker runs on its own thread."""
        worker = threading.Thread(
            target=self.node.run, args=(stop,), name="viewer-feed", daemon=True
        )
        worker.start()
        period = 1.0 / max(self.options.rate, 0.1)
        follow_period = 1.0 / max(self.options.follow_rate, 0.1)
        next_t, next_follow, version = time.monotonic(), 0.0, -1
        next_panel = 0.0
        while not stop.is_set():
            snap = self.state.snapshot()
            changed = snap.version != version
            if changed or time.monotonic() >= next_panel:  # ages ("stale 3.2 s") move on
                version = snap.version
                next_panel = time.monotonic() + PANEL_REFRESH
                try:
                    if changed:
                        self.scene.update(snap)
                    self.panel.update(snap)
                except Exception:  # a drawing bug must not take the dashboard down
                    self.render_failures += 1
                    n = self.render_failures
                    if n <= 5 or n % 100 == 0:  # a bug that repeats every frame: not every one
                        log.exception("render failed (%d so far)", n)
                if not self._framed and self.scene.walls:
                    self.frame_world()
            now = time.monotonic()
            r = snap.robots.get(self.panel.robot_dd.value)
            if self.panel.follow and r is not None and r.truth is not None and now >= next_follow:
                next_follow = now + follow_period
                for client in self.server.get_clients().values():
                    place_camera(client, self.scene, (r.truth.x, r.truth.y))
            next_t += period
            stop.wait(max(0.0, next_t - time.monotonic()))
            next_t = max(next_t, time.monotonic() - period)
        worker.join(2.0)

    def close(self) -> None:
        """Undeclare the node's subscriptions, stop the web server, close the operator's
        session."""
        self.node.close()
        self.server.stop()
        if self.operator is not None:
            self.operator.close()


def make_gate(bus_cfg: bus.BusConfig, host: str) -> Gate:
    """The buttons' lock for a dashboard bound to ``host``: locked beyond loopback, unlocked by
    the operator's password when the credentials folder holds ``operator.secret``."""
    locked = beyond_loopback(host)
    secret = None
    if locked and bus_cfg.credentials and bus.auth.has_secret(bus_cfg.credentials, "operator"):
        try:
            secret = bus.auth.secret(bus_cfg.credentials, "operator")[1]
        except bus.CredentialsError as exc:  # too open or malformed: no way to unlock
            log.error("%s", exc)
    if locked:
        how = "type the operator secret to unlock" if secret else "no operator secret: read-only"
        log.warning("dashboard bound to %s (beyond loopback): buttons locked, %s", host, how)
    return Gate(secret, locked)


def main(
    bus_cfg: bus.BusConfig, options: ViewerOptions, stop: threading.Event | None = None, ready=None
) -> int:
    """Serve the dashboard until ``stop`` is set; ``ready(url)`` is called once it listens."""
    stop = stop or threading.Event()
    with bus.open_session(bus_cfg) as session, node.tokens(session, bus_cfg.keys.alive("viewer")):
        viewer = Viewer(session, bus_cfg, options)
        try:
            print(f"brooks viewer: {viewer.url}", flush=True)
            if ready is not None:
                ready(viewer.url)
            viewer.run(stop)
        finally:
            viewer.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The cli's flags: address, port, update rate and map point size, plus log and bus flags."""
    p = node.parser("brooks viewer", __doc__.splitlines()[0], "viewer")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument(
        "--port",
        type=node.number(int, 0, 65535),
        default=8080,
        help="HTTP port (0 = any free port)",
    )
    p.add_argument(
        "--rate", type=node.number(float, 0.1, 60), default=10.0, help="browser updates per second"
    )
    p.add_argument(
        "--point-size",
        type=node.number(float, 0, 1, open_low=True),
        default=0.03,
        help="largest map point size, m, in (0, 1] (denser maps draw smaller)",
    )
    return p


def cli(argv: list[str]) -> int:
    """``brooks viewer``: parse and check the flags (exit 2 on bad ones), then serve."""
    parser = build_parser()
    args = parser.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, parser)
    options = ViewerOptions(
        host=args.host, port=args.port, rate=args.rate, point_size=args.point_size
    )
    return node.run(args, main, bus_cfg, options)
