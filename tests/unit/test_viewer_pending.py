"""A dashboard button's press: pending (line and greyed button) before its request goes out,
then the answer with its time; a press while the request is out is refused; a failing request
is an answer, not a crash. Fake handles; the browser's view is tests/integration/
test_viewer_controls.py."""

from __future__ import annotations

import threading

import viser
from brooks.viewer import panel
from brooks.viewer.controls import Control, Lines, pending_text, result_text
from brooks.viewer.scene import Scene
from brooks.viewer.state import StackState


class Handle:
    """A markdown or button handle: records what was written."""

    def __init__(self):
        self.content = ""
        self.disabled = False


class Note:
    """A notification handle."""

    def __init__(self, title, body, **kw):
        self.title, self.body, self.loading = title, body, kw.get("loading", False)
        self.with_close_button = kw.get("with_close_button", True)
        self.auto_close_seconds = kw.get("auto_close_seconds")


class Client:
    """A browser: the notifications it was sent."""

    def __init__(self):
        self.notes: list[Note] = []

    def add_notification(self, title, body, **kw):
        self.notes.append(Note(title, body, **kw))
        return self.notes[-1]


def test_pending_shows_before_the_request_then_the_answer_and_its_time():
    line, button, client = Handle(), Handle(), Client()
    seen = []
    clock = iter([10.0, 10.25])

    flushed = []

    def action():
        # while the request is out: the line says pending, the button is grey, the browser
        # has a loading notification, and all that was flushed to the browsers
        seen.append((line.content, button.disabled, client.notes[-1].loading, len(flushed)))
        return "kill wander: ok wander stopped"

    c = Control(
        "kill wander",
        action,
        line,
        Lines(),
        clock=lambda: next(clock),
        flush=lambda: flushed.append(line.content),
    )
    c.button = button
    assert c.press(client) == "kill wander: ok wander stopped"
    assert seen == [(pending_text("kill wander"), True, True, 1)]
    assert flushed == [pending_text("kill wander")]  # flushed once, with the pending line
    assert line.content == "kill wander: ok wander stopped · 0.25 s"
    assert line.content == result_text("kill wander: ok wander stopped", 0.25)
    assert button.disabled is False
    note = client.notes[-1]
    assert (note.body, note.loading, note.auto_close_seconds) == (
        "kill wander: ok wander stopped",
        False,
        4.0,
    )


def test_a_second_press_while_pending_is_refused_and_sends_nothing():
    line, client = Handle(), Client()
    inside, release = threading.Event(), threading.Event()
    calls = []

    def action():
        calls.append(1)
        inside.set()
        release.wait(5)
        return "sim pause: ok"

    c = Control("pause sim", action, line, Lines())
    worker = threading.Thread(target=c.press, args=(client,))
    worker.start()
    assert inside.wait(5)
    assert c.press(client) is None  # still out: refused, told so
    assert client.notes[-1].body == "still pending"
    release.set()
    worker.join(5)
    assert calls == [1]
    assert line.content.startswith("sim pause: ok · ")


def test_a_failing_request_is_an_answer():
    line = Handle()

    def action():
        raise RuntimeError("router gone")

    c = Control("reset sim", action, line, Lines())
    assert c.press(None) == "reset sim: failed: router gone"
    assert line.content.startswith("reset sim: failed: router gone · ")
    assert c.press(None) is not None  # not stuck pending


def test_the_panel_buttons_write_pending_on_their_own_section_line():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:

        class Acts:
            def sim(self, op):
                return f"sim {op}: ok"

            def behaviour(self, op, name, impl="", robot="r0", names=None):
                return f"{op} {name}: ok names={sorted(names) if names else names}"

        p = panel.Panel(server, Scene(server), actions=Acts(), state=StackState())
        assert p.controls["pause sim"].line is p.sim_md
        assert p.controls["swap"].line is p.act_md
        assert p.controls["pause sim"].press(None) == "sim pause: ok"
        assert p.sim_md.content.startswith("sim pause: ok · ")
        # no supervisor table yet: the action is left to ask (names None)
        assert p.controls["swap"].press(None).endswith("names=None")
        assert p.act_md.content.startswith("swap ")
    finally:
        server.stop()
