"""Liveliness on the bus: who holds a token under a key now (``alive_names``), and a bounded,
kept-current set of them (``Liveliness``).
"""

from __future__ import annotations

import logging
import threading

import zenoh

from brooks.keys import is_chunk
from brooks.logs import clip

log = logging.getLogger("brooks.bus")


def alive_names(session: zenoh.Session, key: str, timeout: float = 1.0) -> set[str]:
    """The last chunk of every liveliness token matching ``key`` now."""
    names = set()
    for reply in session.liveliness().get(key, timeout=timeout):
        if reply.ok is not None:
            names.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return names


MAX_TOKENS = 64
"""Live names a ``Liveliness`` tracks under one key expression; more are ignored and counted."""


class Liveliness:
    """Tracks the tokens under a key expression; ``names`` is the live set, kept current.

    Bounded: names that are no valid key chunk (``brooks.keys.check_chunk``, at most 64
    characters) and names beyond ``MAX_TOKENS`` are ignored and counted in ``ignored``."""

    def __init__(self, session: zenoh.Session, key: str, limit: int = MAX_TOKENS):
        self._lock = threading.Lock()
        self._names: set[str] = set()
        self.limit = limit
        self.ignored = 0
        self.changed = threading.Event()
        self._sub = session.liveliness().declare_subscriber(key, self._on, history=True)

    def _on(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind != zenoh.SampleKind.PUT:
                self._names.discard(name)
            elif is_chunk(name) and len(self._names) < self.limit:
                self._names.add(name)
            else:
                self.ignored += 1
                if self.ignored <= 10 or self.ignored % 100 == 0:
                    log.warning("ignored liveliness token #%d: %s", self.ignored, clip(name, 80))
                return
        self.changed.set()

    @property
    def names(self) -> set[str]:
        """A copy of the names live now."""
        with self._lock:
            return set(self._names)

    def undeclare(self) -> None:
        """Stop tracking: the liveliness subscriber is withdrawn, ``names`` stays as it was."""
        self._sub.undeclare()
