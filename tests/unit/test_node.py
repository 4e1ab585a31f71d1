"""brooks.node: the argument checkers refuse what they should (exit 2 with a message), ``run``
ends on SIGTERM and SIGINT, and ``tokens`` are held for the ``with`` body only."""

from __future__ import annotations

import argparse
import os
import signal

import pytest
from conftest import wait_for

from brooks import bus, node


def parse(kind, value: str):
    """``value`` through a parser whose ``--x`` has type ``kind``; SystemExit on refusal."""
    p = argparse.ArgumentParser(prog="t")
    p.add_argument("--x", type=kind)
    return p.parse_args([f"--x={value}"]).x


REFUSED = [
    (node.positive(float), "abc", "is not a number"),
    (node.positive(float), "nan", "must be finite"),
    (node.positive(float), "inf", "must be finite"),
    (node.positive(float), "-inf", "must be finite"),
    (node.positive(float), "0", "must be > 0"),
    (node.positive(float), "-1.5", "must be > 0"),
    (node.positive(int), "1.5", "is not an integer"),
    (node.positive(int), "0", "must be > 0"),
    (node.number(float, 0, 1), "nan", "must be finite"),
    (node.number(float, 0, 1), "1.01", "must be in [0, 1]"),
    (node.number(float, 0, 1, open_high=True), "1", "must be in [0, 1)"),
    (node.number(float, 0, 60, open_low=True), "0", "must be in (0, 60]"),
    (node.number(float, 0, 60, open_low=True), "61", "must be in (0, 60]"),
    (node.number(int, 0), "-3", "must be >= 0"),
    (node.number(int, 0, 65535), "65536", "must be in [0, 65535]"),
    (node.number(int, 0, 65535), "port", "is not an integer"),
]


@pytest.mark.parametrize("kind,value,why", REFUSED)
def test_checkers_refuse_with_exit_2_and_a_message(kind, value, why, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(kind, value)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --x" in err and why in err, err


@pytest.mark.parametrize(
    "kind,value,want",
    [
        (node.positive(float), "2.5", 2.5),
        (node.positive(float), "1e-9", 1e-9),
        (node.positive(int), "3", 3),
        (node.number(float, 0, 1), "0", 0.0),
        (node.number(float, 0, 1), "1", 1.0),
        (node.number(float, 0, 1, open_high=True), "0.999", 0.999),
        (node.number(float, 0, 60, open_low=True), "60", 60.0),
        (node.number(int, 0), "0", 0),
    ],
)
def test_checkers_take_what_is_in_range(kind, value, want):
    got = parse(kind, value)
    assert got == want and type(got) is type(want)


@pytest.fixture
def handlers():
    """Restore the SIGTERM and SIGINT handlers that ``node.run`` replaces."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_sets_the_stop_event_on_a_signal(sig, handlers):
    seen = {}

    def main(a, b, stop):
        seen["args"] = (a, b)
        os.kill(os.getpid(), sig)
        seen["stopped"] = stop.wait(5.0)  # the handler runs in the main thread, right away
        return 7

    args = argparse.Namespace(log_level="WARNING")
    assert node.run(args, main, "a", "b") == 7
    assert seen == {"args": ("a", "b"), "stopped": True}


def test_parser_has_the_log_level_and_bus_flags():
    p = node.parser("brooks t", "a test")
    args = p.parse_args(["--log-level", "DEBUG", "--zenoh-mode", "peer", "--namespace", "x"])
    assert args.log_level == "DEBUG"
    cfg = bus.bus_from_args(args, p)
    assert cfg.mode == "peer" and cfg.namespace == "x"


@pytest.mark.timeout(60)
def test_tokens_are_held_in_the_body_and_undeclared_on_exit(router, client):
    keys = router.keys
    names = lambda: bus.alive_names(router.session, keys.alive_all(), timeout=1.0)  # noqa: E731
    with node.tokens(client, keys.alive("t1"), keys.alive("t2")) as held:
        assert len(held) == 2
        wait_for(lambda: {"t1", "t2"} <= names(), 10, what="both tokens")
    wait_for(lambda: not ({"t1", "t2"} & names()), 10, what="both tokens to go")


@pytest.mark.timeout(60)
def test_tokens_are_undeclared_when_the_body_raises(router, client):
    keys = router.keys
    names = lambda: bus.alive_names(router.session, keys.alive_all(), timeout=1.0)  # noqa: E731
    with pytest.raises(RuntimeError), node.tokens(client, keys.alive("t3")):
        wait_for(lambda: "t3" in names(), 10, what="the token")
        raise RuntimeError("the body failed")
    wait_for(lambda: "t3" not in names(), 10, what="the token to go")
