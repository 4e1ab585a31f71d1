"""A dashboard button that answers at once: pending on the press, the reply when it comes.

``Control.press`` runs on viser's GUI thread pool. Before the request goes out it greys the
button, writes ``pending: kill wander …`` on its section's status line and opens a loading
notification for the browser that pressed; the request then runs on that same pool thread (a
``bus.request`` blocks only it; the pending writes are already queued for the browser), and its
answer replaces the pending line, with the time it took, and closes the notification's spinner.
The pending writes are flushed and the request waits ``HOLD_S`` so a fast answer cannot
overwrite the pending line before it is sent.
A second press of a button whose request is still out is refused ("still pending"), so a
double click does not kill twice.
"""

from __future__ import annotations

import logging
import threading
import time

from brooks.logs import clip

log = logging.getLogger("brooks.viewer")

NOTE_S = 4.0
"""s a result notification stays open."""
HOLD_S = 0.05
"""s the request waits after the pending writes are flushed: viser keeps only the newest value
of a property per 1/60 s send window, so an answer faster than that would replace the pending
line before it was ever sent (seen: a 6 ms ``sim pause`` showed no pending)."""


def pending_text(label: str) -> str:
    """The status line while ``label``'s request is out: ``**pending**: kill wander …``."""
    return f"**pending**: {label} …"


def result_text(text: str, seconds: float) -> str:
    """The status line once answered: the action's text and the s it took, e.g.
    ``kill wander: ok wander stopped · 0.31 s``."""
    return f"{text} · {seconds:.2f} s"


class Lines:
    """Markdown handles written from several threads, each only when its text changed."""

    def __init__(self):
        self._texts: dict[int, str] = {}
        self._lock = threading.Lock()

    def set(self, handle, text: str) -> None:
        """Write ``text`` to ``handle`` unless it already shows it."""
        with self._lock:
            if self._texts.get(id(handle)) == text:
                return
            self._texts[id(handle)] = text
        handle.content = text


class Control:
    """One button's press: pending state, the request, the answer. ``action() -> str`` does
    the request; ``line`` is the section's status markdown; ``lines`` writes it."""

    def __init__(self, label: str, action, line, lines: Lines, clock=time.monotonic, flush=None):
        self.label, self.action, self.line, self.lines = label, action, line, lines
        self.clock, self.flush = clock, flush  # flush: the viser server's, sends at once
        self.button = None  # the viser button, set by the panel (greyed while pending)
        self._busy = threading.Lock()
        self.last: tuple[str, float] | None = None  # (answer, s) of the last request

    def press(self, client=None) -> str | None:
        """Act on one press from ``client`` (viser's ClientHandle, or None); the answer text,
        None when a request of this button is still out."""
        if not self._busy.acquire(blocking=False):
            if client is not None:
                client.add_notification(self.label, "still pending", auto_close_seconds=2.0)
            return None
        t0 = self.clock()
        try:
            self._grey(True)
            self.lines.set(self.line, pending_text(self.label))
            note = None
            if client is not None:
                note = client.add_notification(
                    self.label, "pending …", loading=True, with_close_button=False
                )
            if self.flush is not None:
                self.flush()  # the pending writes leave now, not with the answer
                time.sleep(HOLD_S)
            try:
                text = self.action()
            except Exception as exc:  # a bug or a bus error must not kill the callback
                log.exception("%s failed", self.label)
                text = f"{self.label}: failed: {clip(exc)}"
            seconds = self.clock() - t0
            self.last = (text, seconds)
            self.lines.set(self.line, result_text(text, seconds))
            if note is not None:
                note.body = text
                note.loading = False
                note.with_close_button = True
                note.auto_close_seconds = NOTE_S
            return text
        finally:
            self._grey(False)
            self._busy.release()

    def _grey(self, on: bool) -> None:
        """Disable the button while its request is out (every browser sees it greyed)."""
        if self.button is not None:
            try:
                self.button.disabled = on
            except Exception:  # removed meanwhile (its behaviour went): nothing to grey
                log.debug("button %s gone", self.label)
