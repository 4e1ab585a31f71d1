"""``Inbox``: the subscriber handler that decodes, checks and counts every sample it is given.

It runs on Zenoh's thread, so a malformed or oversized message is rejected (counted, and logged
for the first ten, then every hundredth) before it can reach a service's logic.
"""

from __future__ import annotations

import logging
import queue
import threading

import zenoh

from brooks.codec import DecodeError, decode, max_bytes
from brooks.logs import clip

log = logging.getLogger("brooks.bus")


class Inbox:
    """A subscriber handler: decode each sample, queue ``(key, message)``, count rejects.

    Runs on Zenoh's thread and never blocks; the service reads ``inbox.queue``. With
    ``on_message`` each accepted ``(key, message)`` goes to ``on_message(key, msg)`` on Zenoh's
    thread instead of the queue: one thread wake-up less per message, for a handler that is short
    and does its own locking (callbacks may run on several threads at once).
    """

    def __init__(
        self,
        expected: type | tuple[type, ...] | None = None,
        name: str = "inbox",
        on_message=None,
        limit: int | None = None,
    ):
        self.expected = expected if isinstance(expected, tuple) or expected is None else (expected,)
        self.limit = limit or max(max_bytes(c) for c in self.expected or (object,))
        """bytes: a larger payload is rejected unread (the expected classes' ``MAX_BYTES``)."""
        self.name = name
        self.on_message = on_message
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.accepted = 0
        self.rejected = 0
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            size = len(sample.payload)
            if size > self.limit:
                raise DecodeError(f"payload of {size} bytes, limit {self.limit}")
            msg = decode(sample.payload.to_bytes())
            if self.expected is not None and not isinstance(msg, self.expected):
                raise DecodeError(f"unexpected message type {type(msg).__name__}")
        except DecodeError as exc:
            self.reject(key, exc)
            return
        with self._lock:
            self.accepted += 1
        if self.on_message is None:
            self.queue.put((key, msg))
            return
        try:
            self.on_message(key, msg)
        except Exception:  # a handler bug must not kill Zenoh's thread
            log.exception("%s: handler failed on %s", self.name, key)

    def reject(self, key: str, reason: object) -> None:
        """Count and log (the first ten, then every hundredth) one dropped message."""
        with self._lock:
            self.rejected += 1
            n = self.rejected
        if n <= 10 or n % 100 == 0:
            log.warning("%s: rejected message #%d on %s: %s", self.name, n, clip(key), clip(reason))

    def get(self, timeout: float | None = None):
        """Next ``(key, message)`` or None after ``timeout`` seconds."""
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self) -> list:
        """Everything queued now."""
        out = []
        while True:
            try:
                out.append(self.queue.get_nowait())
            except queue.Empty:
                return out
