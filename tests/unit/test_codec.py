"""Every message type round-trips; every decoder rejects garbage with DecodeError."""

from __future__ import annotations

import dataclasses
import math
import random

import msgpack
import pytest

from brooks import messages as m
from brooks.codec import DecodeError, decode, encode, registered

CMD = m.Command(robot="r0", tick=3, t=0.3, v=0.2, heading=0.5, source="test")

SAMPLES = [
    m.Sonar(robot="r0", tick=1, t=0.1, ranges=[1.0] * 16, max_range=5.0),
    m.Odom("r0", 1, 0.1, 1.0, 2.0, 0.5, 0.1, 0.0, 100, -100, False),
    m.Truth("r0", 1, 0.1, 1.0, 2.0, 0.5, 0.1, 0.0, 0.3, False),
    CMD,
    m.Command(robot="r0", tick=3, t=0.3, v=0.0, rot_vel=-0.3),
    m.Channel(value=0.1, strength=0.5),
    m.Desire("r0", "avoid", 3, 0.3, 70, "TURN_LEFT", vel=m.Channel(0.025), heading=m.Channel(2.3)),
    m.Desire("r0", "wander", 3, 0.3, 50, "IDLE"),
    m.Desire("r0", "follow", 3, 0.3, 60, "FOLLOW", report=[m.Metric("error_m", -0.04)]),
    m.Metric("nearest_m", 0.31),
    m.BehaviourStatus("avoid", 70, "IDLE", True, True, False, False),
    m.BehaviourStatus("avoid", 70, "IDLE", True, True, False, False, report=[m.Metric("a", 1)]),
    m.ArbiterStatus(
        "r0", 3, 0.3, "avoid", [m.BehaviourStatus("a", 1, "S", True, True, True, False)], CMD
    ),
    m.Pose("r0", 3, 0.3, 1.0, 2.0, -3.0),
    m.MapPoints("r0", 3, 0.3, 0, [1.0, 2.0, 3.0, 4.0]),
    m.MapLines("r0", 3, 0.3, [0.0, 0.0, 1.0, 1.0]),
    m.MapSnapshot("r0", 3, 7, [1.0, 2.0], [0.0, 0.0, 1.0, 1.0]),
    m.RobotInfo(
        "r0",
        "peoplebot",
        0.34,
        0.333,
        0.0975,
        78400,
        0.75,
        1.74,
        [0.1],
        [0.0],
        [0.0],
        5.0,
        1.0,
        2.0,
        0.0,
    ),
    m.WorldInfo("arena", [0.0, 0.0, 1.0, 0.0], [], ["r0"], 0.1, "lockstep"),
    m.Clock(5, 0.5, "realtime", 1.0, False),
    m.SimControl(op="teleport", robot="r0", x=1.0, y=2.0, theta=0.1),
    m.Reply(ok=True, message="done"),
    m.ServiceInfo("avoid", "behaviour", "avoid", 1234, "running", 0, 1.5),
    m.SupervisorRequest(op="swap", name="wander", impl="spiral"),
    m.SupervisorReply(ok=True, services=[m.ServiceInfo("sim", "sim", "", 1, "running", 0, 2.0)]),
]


def test_every_registered_type_has_a_sample():
    assert {type(s).__name__ for s in SAMPLES} == set(registered())


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip(msg):
    back = decode(encode(msg))
    assert back == msg
    assert type(back) is type(msg)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_garbage_is_rejected(msg):
    """Random bytes, truncations, wrong types and non-finite numbers all raise DecodeError."""
    data = encode(msg)
    rng = random.Random(42)
    for cut in range(0, len(data) - 1, max(1, len(data) // 7)):
        with pytest.raises(DecodeError):
            decode(data[:cut])
    for _ in range(50):
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        try:
            decode(junk)
        except DecodeError:
            pass  # the only exception allowed
    plain = msgpack.unpackb(data)
    for field in dataclasses.fields(msg):
        for bad in ("text", [1, "x"], {"a": 1}, float("nan"), float("inf")):
            if bad == "text" and isinstance(plain[field.name], str):
                continue
            broken = dict(plain, **{field.name: bad})
            with pytest.raises(DecodeError):
                decode(msgpack.packb(broken))
    del plain[dataclasses.fields(msg)[0].name]
    with pytest.raises(DecodeError):
        decode(msgpack.packb(plain))


def test_decode_checks_expected_type():
    with pytest.raises(DecodeError, match="expected Command"):
        decode(encode(SAMPLES[0]), m.Command)


def test_unknown_type_and_field():
    with pytest.raises(DecodeError, match="unknown message type"):
        decode(msgpack.packb({"type": "Nope"}))
    plain = msgpack.unpackb(encode(CMD))
    plain["extra"] = 1
    with pytest.raises(DecodeError, match="unknown field"):
        decode(msgpack.packb(plain))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"v": math.nan},
        {"v": math.inf},
        {"v": 50.0},
        {"rot_vel": 100.0},
        {"heading": 1e9},
        {"heading": 0.1, "rot_vel": 0.1},
    ],
)
def test_absurd_commands_cannot_be_built(kwargs):
    base = {"robot": "r0", "tick": 0, "t": 0.0, "v": 0.0} | kwargs
    with pytest.raises(DecodeError):
        m.Command(**base)


def test_sonar_lengths_and_ranges_checked():
    with pytest.raises(DecodeError):
        m.Sonar("r0", 0, 0.0, [], 5.0)
    with pytest.raises(DecodeError):
        m.Sonar("r0", 0, 0.0, [6.0], 5.0)
    with pytest.raises(DecodeError):
        m.Channel(0.0, strength=1.5)


def test_numpy_floats_are_numbers_bools_are_not():
    import numpy as np

    odom = m.Odom("r0", 1, np.float64(0.1), np.float64(1.0), 2.0, 0.5, 0.1, 0.0, 1, 2, False)
    assert type(odom.t) is float and decode(encode(odom)) == odom
    sonar = m.Sonar("r0", 1, 0.1, list(np.ones(16)), 5.0)
    assert all(type(r) is float for r in sonar.ranges)
    with pytest.raises(DecodeError, match="expected a number"):
        m.Pose("r0", 1, 0.1, True, 0.0, 0.0)


def test_bounds_shared_by_every_message():
    """Ticks and epochs are non-negative, ints stay within 2**53, robot ids within 64 chars."""
    good = dict(robot="r0", tick=1, t=0.1, ranges=[1.0] * 16, max_range=5.0)
    for bad in ({"tick": -1}, {"epoch": -3}, {"tick": 2**62}, {"robot": "r" * 65}):
        with pytest.raises(DecodeError):
            m.Sonar(**(good | bad))
        plain = msgpack.unpackb(encode(m.Sonar(**good))) | bad
        with pytest.raises(DecodeError):
            decode(msgpack.packb(plain))
    with pytest.raises(DecodeError, match="longer than 64"):
        m.Desire("r0", "a" * 100, 3, 0.3, 70, "S")


def test_oversized_payloads_are_refused_before_parsing():
    big = msgpack.packb({"type": "Odom", "robot": "x" * (70 << 10)})
    with pytest.raises(DecodeError, match="limit"):
        decode(big, m.Odom)
    huge = b"\x00" * ((64 << 20) + 1)  # past the largest class limit
    with pytest.raises(DecodeError, match="limit"):
        decode(huge)


def test_errors_about_outside_text_are_short():
    """A 10 MB type tag must not become a 10 MB log line or reply."""
    for plain in ({"type": "T" * 5000}, {"type": "Reply", "ok": True, "k" * 5000: 1}):
        with pytest.raises(DecodeError) as info:
            decode(msgpack.packb(plain))
        assert len(str(info.value)) < 300
    with pytest.raises(DecodeError) as info:
        decode(encode(m.Reply(ok=True)), m.SimControl)
    assert len(str(info.value)) < 300


def test_absurd_but_finite_values_are_refused():
    """A desire for 1e12 m/s would make an absurd command: it is refused where it arrives."""
    for name, value in (("vel", 1e12), ("vel", 1e300), ("rot_vel", -50.0), ("max_vel", 6.0)):
        with pytest.raises(DecodeError):
            m.Desire("r0", "avoid", 3, 0.3, 70, "S", **{name: m.Channel(value)})
    with pytest.raises(DecodeError):
        m.Sonar("r0", 0, 0.0, [1e3], 1e3)
    with pytest.raises(DecodeError):
        m.Pose("r0", 1, 0.1, 1e16, 0.0, 0.0)
    assert m.Desire("r0", "avoid", 3, 0.3, 70, "S", vel=m.Channel(0.75)).vel.value == 0.75
