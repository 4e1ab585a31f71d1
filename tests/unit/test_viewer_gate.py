"""The dashboard's lock (``brooks.viewer.gate``): loopback or not, per-browser unlocking, wrong
secrets, no operator secret, refusals counted."""

from __future__ import annotations

import pytest
from brooks.viewer.gate import LOCKED, NO_OPERATOR, Gate, beyond_loopback


@pytest.mark.parametrize(
    ("host", "beyond"),
    [
        ("127.0.0.1", False),
        ("127.0.0.2", False),
        ("localhost", False),
        ("LOCALHOST", False),
        ("::1", False),
        ("[::1]", False),
        ("0.0.0.0", True),
        ("::", True),
        ("192.168.1.20", True),
        ("robot-lab.example", True),
    ],
)
def test_beyond_loopback(host, beyond):
    assert beyond_loopback(host) is beyond


def test_on_loopback_every_click_acts_without_a_secret():
    gate = Gate(None, beyond_loopback=False)
    assert gate.allowed(1) and gate.allowed(None)
    assert gate.refusal(1, "pause sim") is None and gate.refused == 0
    assert gate.unlock(1, "anything") and not gate.can_unlock


def test_beyond_loopback_each_browser_unlocks_on_its_own():
    gate = Gate("s3cret", beyond_loopback=True)
    assert gate.can_unlock and not gate.allowed(1) and not gate.allowed(2)
    assert gate.refusal(1, "pause sim") == LOCKED
    assert not gate.unlock(1, "wrong") and not gate.allowed(1) and gate.wrong == 1
    assert not gate.unlock(1, "") and gate.wrong == 2
    assert gate.unlock(1, "s3cret") and gate.allowed(1)
    assert not gate.allowed(2), "one browser's secret unlocked another"
    assert gate.refusal(1, "pause sim") is None
    assert gate.refusal(2, "pause sim") == LOCKED and gate.refusal(None, "x") == LOCKED
    assert gate.refused == 3
    assert not gate.unlock(1, "s3cret-not") and not gate.allowed(1), "a wrong one locks again"
    gate.unlock(1, " s3cret\n")  # pasted with a newline
    assert gate.allowed(1)
    gate.lock(1)
    assert not gate.allowed(1)


def test_beyond_loopback_without_an_operator_secret_refuses_everything():
    gate = Gate(None, beyond_loopback=True)
    assert not gate.can_unlock
    assert not gate.unlock(1, "") and not gate.unlock(1, "None")
    assert gate.refusal(1, "reset sim") == NO_OPERATOR and gate.refused == 1
    assert "operator.secret" in gate.state_text(1)


def test_state_text_says_what_a_browser_may_do():
    assert "loopback" in Gate(None, False).state_text(1)
    gate = Gate("pw", True)
    assert LOCKED in gate.state_text(1)
    gate.unlock(1, "pw")
    assert "unlocked" in gate.state_text(1) and LOCKED in gate.state_text(2)
