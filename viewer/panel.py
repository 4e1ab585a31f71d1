"""The side panel: clock, health, behaviours and their buttons, live plots, layers, map saving.

``Panel.update(snap)`` runs on the render loop and writes a GUI value only when its text
changed (the text itself comes from ``brooks.viewer.text``); the plots are re-sent at most
``PLOT_PERIOD`` s apart. Button callbacks run on viser's thread pool and call
``brooks.viewer.actions`` only if the ``brooks.viewer.gate.Gate`` allows the browser that
clicked; a dashboard that listens beyond loopback adds an "Operator" folder where each browser
(its own per-client GUI) types the operator's secret to unlock its buttons.
The behaviour controls follow the chosen robot's behaviours (the arbiter's rows and the
supervisor's behaviour services), at most ``MAX_BEHAVIOURS`` of them, so a flood of names
cannot grow the page.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import viser
from brooks.viewer.actions import Actions
from brooks.viewer.controls import Control, Lines
from brooks.viewer.gate import Gate
from brooks.viewer.scene import LAYERS, Scene
from brooks.viewer.state import MAX_BEHAVIOURS, Snapshot, own_services
from brooks.viewer.text import behaviour_text, clock_text, health_text

from brooks.behaviour import registered
from brooks.logs import clip
from brooks.mapfile import format_map, from_flat
from brooks.mapimage import DASHBOARD_WIDTH_PX, render_png

LABEL = 40
"""Characters of a behaviour name in a folder or button label."""

log = logging.getLogger("brooks.viewer")

MASK = (
    "<style>.mantine-Flex-root:has(label[for='UUID']) input"
    " { -webkit-text-security: disc; text-security: disc; }</style>"
)
"""CSS masking the secret field's characters (UUID: the field's viser id) where the browser
honours ``-webkit-text-security`` (Chromium does); viser has no password input, and the server
empties the field as soon as the secret is read."""

PLOT_PERIOD = 1.0
"""s (wall) between plot updates: each re-sends the whole minute shown."""
PLOT_POINTS = 150
"""Most samples per plotted series (the minute at 0.4 s spacing; ~3.6 kB per plot update)."""


def _timed_rows(a: np.ndarray) -> np.ndarray:
    """Rows with a finite time, at least two (uPlot draws nothing from fewer: then two rows
    with no values). NaN values stay: their series are drawn as points, so a NaN is a gap."""
    a = a[np.isfinite(a[:, 0])]
    if len(a) >= 2:
        return a
    out = np.full((2, a.shape[1]), np.nan)
    out[:, 0] = (0.0, 1.0)
    return out


def plot_arrays(r) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """((t, follow's error_m), (t, avoid's nearest_m, true clearance)) over the last minute,
    thinned to PLOT_POINTS. The behaviour series are what follow and avoid reported
    (``brooks.viewer.robot.PLOT_REPORTS``); a sample without a report (the behaviour not
    running, late or not reporting: follow with no edge in range, avoid with no echo) is NaN,
    a gap in the plot, never a value the dashboard made up."""
    a = np.asarray(r.plot if r is not None else [], dtype=np.float64).reshape(-1, 4)
    a = a[:: max(1, math.ceil(len(a) / PLOT_POINTS))]  # thin to bound the bytes per update
    e = _timed_rows(a[:, :2])
    n = _timed_rows(a[:, [0, 2, 3]])
    return (e[:, 0], e[:, 1]), (n[:, 0], n[:, 1], n[:, 2])


Y_STEP = 0.1
"""m: a plot's y range is its values' range rounded out to this, so it changes (and is re-sent)
rarely."""


def plot_scales(series) -> dict:
    """uPlot scales for one plot: x automatic; y the finite values of ``series`` (the y arrays)
    rounded out to ``Y_STEP`` with at least half a step of margin. uPlot's automatic y range
    breaks when a series starts with NaN (nothing is drawn; checked in Debian's Chromium), and a
    gap at the start is common (follow has no edge yet), so the range is set here; automatic
    when nothing is finite (an empty plot)."""
    values = np.concatenate([np.asarray(s, dtype=np.float64) for s in series])
    values = values[np.isfinite(values)]
    if not len(values):
        return {"x": {"time": False, "auto": True}, "y": {"auto": True}}
    lo = Y_STEP * math.floor(values.min() / Y_STEP - 0.5)
    hi = Y_STEP * math.ceil(values.max() / Y_STEP + 0.5)
    return {
        "x": {"time": False, "auto": True},
        "y": {"auto": False, "range": (round(lo, 6), round(hi, 6))},
    }


def _dots(label: str, colour: str) -> dict:
    """A uPlot series drawn as points only: uPlot joins a line across NaN, points leave a gap."""
    dot = {"show": True, "size": 4, "fill": colour, "stroke": colour}
    return {"label": label, "stroke": colour, "width": 0, "points": dot}


class Panel:
    """Builds the GUI once and keeps it current."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: Scene,
        actions: Actions,
        state,
        gate: Gate | None = None,
    ):
        self.server, self.scene, self.actions, self.state = server, scene, actions, state
        self.gate = gate or Gate(None, beyond_loopback=False)
        gui = server.gui
        self.operator_box = gui.add_folder("Operator") if self.gate.locked else None
        self._lines = Lines()  # markdown writes (render loop and button threads)
        self.controls: dict[str, Control] = {}  # button label -> its pending/answer logic
        self._client_md: dict[int, object] = {}  # client id -> its lock line (locked only)
        self.behaviour_rows: dict[str, object] = {}  # behaviour name -> its GUI folder
        self._swap_names: dict[str, str] = {}  # swap dropdown label -> behaviour name
        self.follow = False
        self.robot = ""
        with gui.add_folder("Simulation"):
            self.clock_md = gui.add_markdown("**sim**: waiting for the simulator")
            self.health_md = gui.add_markdown("**services**: waiting for the supervisors")
            for op in ("pause", "resume", "reset"):
                self._button(f"{op} sim", lambda op=op: self.actions.sim(op))
            self.sim_md = gui.add_markdown(" ")  # pending, then the answer, under the buttons
            for op in ("pause", "resume", "reset"):
                self.controls[f"{op} sim"].line = self.sim_md
        with gui.add_folder("Robot"):
            self.robot_dd = gui.add_dropdown("robot", ("-",), initial_value="-")
            self.behaviour_md = gui.add_markdown("no robot yet")
        with gui.add_folder("Behaviours"):
            self.act_md = gui.add_markdown(" ")  # pending, then the answer
            self.behaviour_box = gui.add_folder("controls")
            self.swap_from = gui.add_dropdown("swap", ("-",), initial_value="-")
            impls = tuple(registered()) or ("-",)
            self.swap_to = gui.add_dropdown("for", impls, initial_value=impls[0])
            self._button(
                "swap",
                lambda: self.actions.behaviour(
                    "swap",
                    self._swap_names.get(self.swap_from.value, self.swap_from.value),
                    self.swap_to.value,
                    self.robot_dd.value,
                    self._service_names(),
                ),
                self.act_md,
            )
        with gui.add_folder("Plots"):
            (e, n) = plot_arrays(None)
            scales = {"x": {"time": False, "auto": True}, "y": {"auto": True}}
            self.err_plot = gui.add_uplot(
                e,
                ({"label": "t (s)"}, _dots("follow's error_m (m)", "blue")),
                scales=scales,
                title="follow error (m)",
                aspect=2.0,
            )
            self.near_plot = gui.add_uplot(
                n,
                (
                    {"label": "t (s)"},
                    _dots("avoid's nearest_m (m)", "red"),
                    {"label": "true clearance (m)", "stroke": "green", "width": 2},
                ),
                scales=scales,
                title="nearest obstacle (m)",
                aspect=2.0,
            )
        self._plot_sent = -math.inf
        self._plot_version = -1  # the snapshot version the plots were last sent from
        self._scales: dict[int, dict] = {}  # id(plot) -> the scales last sent
        with gui.add_folder("Layers"):
            for layer in LAYERS:
                box = gui.add_checkbox(layer, initial_value=True)
                box.on_update(
                    lambda ev, layer=layer: self.scene.set_visible(layer, ev.target.value)
                )
            follow = gui.add_checkbox("follow robot", initial_value=False)
            follow.on_update(lambda ev: setattr(self, "follow", ev.target.value))
        with gui.add_folder("Map"):
            save_png = gui.add_button("save map PNG")
            save_png.on_click(lambda ev: self._download(ev, "png"))
            save_map = gui.add_button("save map .map")
            save_map.on_click(lambda ev: self._download(ev, "map"))

    def _service_names(self) -> set[str] | None:
        """The supervisors' service names as the dashboard last heard them (their tables come
        every second), so a button needs no ``list`` request first; None before any table."""
        services = self.state.snapshot().services
        return None if services is None else {s.name for s in services}

    def _button(self, label: str, action, line=None) -> viser.GuiButtonHandle:
        """A button whose ``action() -> str`` shows ``pending: <label> …`` on ``line`` (the
        section's status markdown, set later when it comes after the buttons) at the press,
        then its answer (``brooks.viewer.controls.Control``)."""
        button = self.server.gui.add_button(label)
        control = Control(label, action, line, self._lines, flush=self.server.flush)
        control.button = button
        self.controls[label] = control

        def on_click(event) -> None:
            client = event.client
            refused = self.gate.refusal(client.client_id if client else None, label)
            if refused is not None:  # nothing goes on the bus; only this user is told
                if client is not None:
                    self.client_says(client, f"{label}: {refused}")
                    client.add_notification(label, refused, auto_close_seconds=4.0)
                return
            control.press(client)

        button.on_click(on_click)
        return button

    def client_connected(self, client: viser.ClientHandle) -> None:
        """A browser joined: if the dashboard is locked, its own lock line, secret field and
        unlock / lock buttons in the Operator folder (per-client GUI: seen by it alone)."""
        if self.operator_box is None:
            return
        cid = client.client_id
        with self.operator_box:
            state_md = client.gui.add_markdown(self.gate.state_text(cid))
            self._client_md[cid] = state_md
            if not self.gate.can_unlock:
                return
            field = client.gui.add_text("operator secret", "", hint="from operator.secret")
            client.gui.add_html(MASK.replace("UUID", field._impl.uuid))  # viser: no public id
            unlock = client.gui.add_button("unlock")
            lock = client.gui.add_button("lock")

        def on_unlock(_event) -> None:
            typed, field.value = field.value, ""  # the secret does not stay in the page
            ok = self.gate.unlock(cid, typed)
            state_md.content = self.gate.state_text(cid) + ("" if ok else " · wrong secret")

        def on_lock(_event) -> None:
            self.gate.lock(cid)
            state_md.content = self.gate.state_text(cid)

        unlock.on_click(on_unlock)
        lock.on_click(on_lock)

    def client_left(self, client: viser.ClientHandle) -> None:
        """A browser left (or reloaded: it comes back as a new, locked client)."""
        self.gate.lock(client.client_id)
        self._client_md.pop(client.client_id, None)

    def client_says(self, client: viser.ClientHandle, text: str) -> None:
        """Show ``text`` on this browser's lock line (the refusal of its click)."""
        md = self._client_md.get(client.client_id)
        if md is not None:
            md.content = f"{self.gate.state_text(client.client_id)}\n\n**{text}**"

    def _download(self, event, kind: str) -> None:
        """Send the chosen robot's map to the browser that pressed the button."""
        snap = self.state.snapshot()
        out = map_download(snap, self.robot_dd.value, kind)
        if out is None or event.client is None:
            log.warning("save map: no robot %r or no client", self.robot_dd.value)
            return
        filename, content, n = out
        event.client.send_file_download(filename, content, save_immediately=True)
        log.info("sent %s (%d points) to client %d", filename, n, event.client.client_id)

    def _set(self, handle, text: str) -> None:
        """Write ``text`` to a markdown handle only when it changed."""
        self._lines.set(handle, text)

    def update(self, snap: Snapshot) -> None:
        """Refresh every panel value from ``snap``."""
        names = tuple(sorted(snap.robots)) or ("-",)
        if tuple(self.robot_dd.options) != names:
            self.robot_dd.options = names
            if self.robot_dd.value not in names:
                self.robot_dd.value = names[0]
        r = snap.robots.get(self.robot_dd.value)
        self._set(self.clock_md, clock_text(snap))
        self._set(self.health_md, health_text(snap))
        self._set(self.behaviour_md, behaviour_text(r, snap.clock, snap.now))
        if r is not None:
            self._behaviour_controls(control_names(r, snap))
        now = time.monotonic()
        fresh = snap.version != self._plot_version  # a silent stack's redraw re-sends nothing
        if fresh and now - self._plot_sent >= PLOT_PERIOD and r is not None and len(r.plot) >= 2:
            self._plot_sent, self._plot_version = now, snap.version
            for plot, data in zip((self.err_plot, self.near_plot), plot_arrays(r), strict=True):
                plot.data = data
                scales = plot_scales(data[1:])
                if scales != self._scales.get(id(plot)):
                    self._scales[id(plot)] = plot.scales = scales

    def _behaviour_controls(self, names: list[str]) -> None:
        """Kill / start / restart buttons for ``names``, folders of others removed; the swap
        dropdown lists the same names (labels clipped, the full name is what is sent)."""
        for name in [n for n in self.behaviour_rows if n not in names]:
            self.behaviour_rows.pop(name).remove()
            for op in ("kill", "start", "restart"):
                self.controls.pop(f"{op} {clip(name, LABEL)}", None)
        for name in names:
            if name in self.behaviour_rows:
                continue
            label = clip(name, LABEL)
            with self.behaviour_box:
                row = self.server.gui.add_folder(label)
                with row:
                    for op in ("kill", "start", "restart"):
                        self._button(
                            f"{op} {label}",
                            lambda op=op, name=name: self.actions.behaviour(
                                op, name, robot=self.robot_dd.value, names=self._service_names()
                            ),
                            self.act_md,
                        )
            self.behaviour_rows[name] = row
        self._swap_names = {clip(n, LABEL): n for n in sorted(self.behaviour_rows)}
        labels = tuple(self._swap_names) or ("-",)
        if tuple(self.swap_from.options) != labels:
            self.swap_from.options = labels
            if self.swap_from.value not in labels:
                self.swap_from.value = labels[0]


def control_names(r, snap: Snapshot) -> list[str]:
    """The behaviours to offer buttons for on robot ``r``: the arbiter's rows that still exist
    (not marked removed), and the supervisor's behaviour services for this robot (so a killed
    one keeps its start button after a reset); at most MAX_BEHAVIOURS, sorted."""
    names = {n for n, b in r.behaviours.items() if b.get("removed") is None}
    names |= set(own_services(r.robot, snap.services, set(snap.robots)) or {})
    return sorted(names)[:MAX_BEHAVIOURS]


def map_download(snap: Snapshot, robot: str, kind: str) -> tuple[str, bytes, int] | None:
    """(file name, content, map points) of ``robot``'s map as ``kind`` ``"png"`` (the core's
    picture, ``brooks.mapimage``, over the world's true walls) or ``"map"`` (``.map`` text);
    None for a robot the snapshot does not hold."""
    r = snap.robots.get(robot)
    if r is None:
        return None
    name = f"{snap.world.name if snap.world else 'map'}-{r.robot}"
    data = from_flat(r.points[: r.n_points], r.lines, name=name)
    if kind == "png":
        walls = snap.world.walls if snap.world else []
        content = render_png(data, walls, min_width_px=DASHBOARD_WIDTH_PX)  # >= 1600 px wide
    else:
        content = format_map(data).encode()
    return f"{name}.{kind}", content, len(data.points)
