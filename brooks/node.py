"""What every service's command line shares: its bus and log flags, argument checkers, the
liveliness tokens it holds, and the ending that runs ``main`` until SIGTERM or SIGINT.

A service module is ``main(bus, options, stop)`` (the work, no argument parsing) and
``cli(argv)`` (parse, check, then ``node.run(args, main, bus, options)``). Bad flags exit 2
through ``parser.error`` before anything joins the bus.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import threading
from collections.abc import Callable, Iterator

from brooks import bus
from brooks.logs import setup_logging


def parser(prog: str, description: str, role: str = "") -> argparse.ArgumentParser:
    """An argument parser with the flags every service takes: ``--log-level`` and the bus's;
    ``role``: the auth role the service logs in as (``brooks.bus.auth.ROLES``)."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")
    bus.add_bus_args(p, role)
    return p


def number(
    kind: type = float,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    open_low: bool = False,
    open_high: bool = False,
):
    """An argparse ``type`` for a finite number in [low, high] (``open_low``, ``open_high``:
    that end excluded); anything else (text, nan, inf, out of range) is a clear argparse
    error, exit 2."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {_article(kind)}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} must be finite")
        if (
            value < low
            or value > high
            or (open_low and value == low)
            or (open_high and value == high)
        ):
            raise argparse.ArgumentTypeError(
                f"{text!r} must be {_range(low, high, open_low, open_high)}"
            )
        return value

    return parse


def _range(low: float, high: float, open_low: bool, open_high: bool) -> str:
    """The range in words: "in [0, 1)", ">= 0", "> 0", "<= 60"."""
    if math.isinf(high):
        return f"{'>' if open_low else '>='} {low:g}"
    if math.isinf(low):
        return f"{'<' if open_high else '<='} {high:g}"
    return f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"


def positive(kind: type = float):
    """An argparse ``type`` for a finite number above 0 (text, nan, inf, 0 and below refused,
    exit 2)."""
    return number(kind, 0, open_low=True)


def _article(kind: type) -> str:
    """What ``kind`` is called in messages: "an integer" or "a number"."""
    return "an integer" if kind is int else "a number"


def stop_on_signals() -> threading.Event:
    """An event that SIGTERM and SIGINT set (call from the main thread)."""
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def run(args: argparse.Namespace, main: Callable[..., int], *main_args, **main_kwargs) -> int:
    """The end of every ``cli``: logging at ``args.log_level``, a stop event set by SIGTERM or
    SIGINT, then ``main(*main_args, stop, **main_kwargs)``; its exit code."""
    setup_logging(args.log_level)
    stop = stop_on_signals()
    return main(*main_args, stop, **main_kwargs)


@contextlib.contextmanager
def tokens(session, *keys: str) -> Iterator[list]:
    """Hold a liveliness token on each key for the body of the ``with``; undeclared on exit,
    so watchers see the service go as soon as it stops (a crash drops them too)."""
    held = [session.liveliness().declare_token(k) for k in keys]
    try:
        yield held
    finally:
        for tok in held:
            with contextlib.suppress(Exception):  # a closed session has dropped them already
                tok.undeclare()
