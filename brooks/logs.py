"""One logging set-up for every service: ``time level name: message`` on stderr; and ``clip``,
which keeps any text that came from outside short enough for a log line or a reply."""

import logging

CLIP = 200
"""Characters of outside text kept in a log line or an error reply."""


def setup_logging(level: str = "INFO") -> None:
    """Log at ``level`` (DEBUG, INFO, WARNING or ERROR; unknown: INFO) to stderr."""
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


def clip(text: object, limit: int = CLIP) -> str:
    """``text`` as a string of at most ``limit`` characters (a long one ends in "...(N chars)")."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[: max(limit - 20, 0)]}...({len(text)} chars)"
