"""Fuzz: over 10,000 malformed and hostile messages on every key and queryable of a running stack.

`brooks up` (real time, the dashboard on, avoid alone so the robot rests in the open) runs as a
real process on its own router. The test then sends random bytes, wrong types, NaN and huge
values, oversized payloads, far-future ticks, foreign epochs and odd names to every key the
services read and every queryable they serve, plus a burst of liveliness tokens with odd names.
Afterwards: no service died or restarted, the robot did not move, each service's memory grew by
at most ``RSS_BOUND_MB`` over the first measured round (after a warm-up round) and at most
``LEAK_BOUND_MB`` over a second one, and each answers a valid request.
"""

from __future__ import annotations

import math
import os
import random
import time
import urllib.request
from dataclasses import replace

import msgpack
import pytest
from conftest import UpStack, wait_for

from brooks import bus
from brooks.codec import decode, encode, registered
from brooks.messages import (
    ArbiterStatus,
    Clock,
    Desire,
    MapSnapshot,
    Odom,
    Reply,
    RobotInfo,
    SimControl,
    Sonar,
    SupervisorReply,
    SupervisorRequest,
    Truth,
    WorldInfo,
)
from brooks.procs import free_port

WARM_UP = 2_000
MESSAGES = 10_500
RSS_BOUND_MB = 40.0
"""MB one service's resident memory may grow over round 2 (see docs/reliability.md)."""
LEAK_BOUND_MB = 5.0
"""MB it may grow over round 3, the same messages again: what a leak would add."""

ODD_NAMES = [
    "",
    "x" * 5000,
    "avoid./../../../../outside",
    "wander.r7",
    "r" * 300,
    "\u00e9\u00e8\u4e2d",
    "a b",
    "$*",
    "name\x00nul",
    "..",
]


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return 0.0


def junk_value(rng: random.Random, depth: int = 0):
    """A random msgpack-able value: the wrong type for almost any field."""
    pick = rng.randrange(12 if depth < 2 else 9)
    return [
        lambda: None,
        lambda: rng.choice([True, False]),
        lambda: rng.randint(-(2**63), 2**64 - 1),
        lambda: rng.choice([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 1e200]),
        lambda: rng.random() * 10 ** rng.randint(-5, 30),
        lambda: rng.choice(ODD_NAMES),
        lambda: os.urandom(rng.randrange(40)),
        lambda: rng.randint(-5, 5),
        lambda: "".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(20))),
        lambda: [junk_value(rng, depth + 1) for _ in range(rng.randrange(5))],
        lambda: {str(junk_value(rng, 2))[:20]: junk_value(rng, depth + 1) for _ in range(3)},
        lambda: [rng.random()] * rng.randrange(100),
    ][pick]()


class Mutator:
    """Turns a valid message into a hostile one: one field wrong, or a wrong type tag, etc."""

    def __init__(self, rng: random.Random, epoch: int, tick: int):
        self.rng, self.epoch, self.tick = rng, epoch, tick

    def __call__(self, msg) -> bytes:
        rng = self.rng
        plain = msgpack.unpackb(encode(msg))
        kind = rng.randrange(10)
        fields = [k for k in plain if k != "type"]
        if kind == 0:  # one field of the wrong type or value
            plain[rng.choice(fields)] = junk_value(rng)
        elif kind == 1:  # a far-future tick of the current epoch
            plain["tick"] = rng.choice([2**62, 2**40, self.tick + 10**6, self.tick + 51])
            plain["epoch"] = self.epoch
        elif kind == 2:  # a foreign epoch, any tick
            plain["epoch"] = rng.randrange(2**31)
            plain["tick"] = rng.choice([0, 1, 5, self.tick + 1, 2**30])
        elif kind == 3:  # an odd name in every string field
            for k in fields:
                if isinstance(plain[k], str):
                    plain[k] = rng.choice(ODD_NAMES)
        elif kind == 4:  # an unknown or long type tag
            plain["type"] = rng.choice(["Nope", "T" * 5000, 5, None, list(registered())[0]])
        elif kind == 5:  # an extra field
            plain["extra" * rng.randrange(1, 300)] = 1
        elif kind == 6:  # a field removed
            plain.pop(rng.choice(fields), None)
        elif kind == 7:  # every float field NaN or huge
            for k in fields:
                if isinstance(plain[k], float):
                    plain[k] = rng.choice([math.nan, 1e300, -1e300, math.inf])
        elif kind == 8:  # physically absurd but well-typed: big wheel jumps, far poses
            for k in ("left_ticks", "right_ticks"):
                if k in plain:
                    plain[k] = rng.choice([10**9, -(10**9), 2**52])
            for k in ("x", "y"):
                if k in plain:
                    plain[k] = rng.choice([1e6, -50.0, 1e15])
            for k in ("vel", "rot_vel", "max_vel"):  # a desire for an absurd but finite motion
                if k in plain:
                    plain[k] = {"value": rng.choice([1e12, 50.0, -1e300]), "strength": 1.0}
            if "max_range" in plain:
                plain["max_range"] = rng.choice([1e300, 1e9, -1.0])
            plain["epoch"], plain["tick"] = self.epoch, self.tick + 1
        else:  # not a map at all
            return msgpack.packb(junk_value(rng))
        try:
            return msgpack.packb(plain)
        except (OverflowError, TypeError, ValueError):
            return os.urandom(rng.randrange(1, 64))


def random_bytes(rng: random.Random) -> bytes:
    return os.urandom(rng.choice([0, 1, 7, 64, 300, 4000]))


class Stack(UpStack):
    """`brooks up --insecure` in real time with the dashboard on a free port, avoid alone: the
    router's access control would drop most hostile messages before any service saw them, and
    this test is about what the services do with what reaches them (tests/integration/
    test_acl.py is about the router)."""

    def __init__(self, tmp_path):
        self.viewer_port = free_port()
        super().__init__(
            tmp_path,
            "--behaviours",
            "avoid",
            "--seed",
            "1",
            "--insecure",
            viewer_port=self.viewer_port,
        )

    def rows(self) -> dict:
        """The supervisor's table as name -> ServiceInfo ({} when it does not answer)."""
        replies = bus.request(
            self.session,
            self.keys.supervisor(),
            SupervisorRequest(op="list"),
            SupervisorReply,
            timeout=5,
        )
        return {s.name: s for s in replies[0].services} if replies else {}


@pytest.fixture
def stack(tmp_path):
    s = Stack(tmp_path)
    yield s
    s.close()


def newest(session, key: str, cls: type, timeout: float = 10.0):
    """The next message on ``key`` that decodes as ``cls``."""
    inbox = bus.Inbox(cls)
    sub = session.declare_subscriber(key, inbox)
    try:
        item = inbox.get(timeout)
        return item[1] if item else None
    finally:
        sub.undeclare()


@pytest.mark.timeout(400)
def test_fuzz_every_key_and_queryable(stack):
    keys, s = stack.keys, stack.session
    want = {"sim", "mapper", "avoid", "arbiter", "viewer"}
    wait_for(
        lambda: (t := stack.rows()) and want <= set(t) and all(r.pid for r in t.values()),
        90,
        what="the stack to run",
    )
    wait_for(lambda: newest(s, keys.arbiter_status("r0"), ArbiterStatus), 60, what="control")
    before = stack.rows()
    pids = {name: row.pid for name, row in before.items()}
    rss_start = {name: rss_mb(pid) for name, pid in pids.items()}
    truth0 = newest(s, keys.truth("r0"), Truth)
    odom0 = newest(s, keys.odom("r0"), Odom)
    sonar0 = newest(s, keys.sonar("r0"), Sonar)
    status0 = newest(s, keys.arbiter_status("r0"), ArbiterStatus)
    clock0 = newest(s, keys.clock(), Clock)
    assert None not in (truth0, odom0, sonar0, status0, clock0)
    assert truth0.epoch == odom0.epoch > 0, "the simulator stamps a run epoch"

    rng = random.Random(9)
    mutate = Mutator(rng, odom0.epoch, odom0.tick)
    desire0 = Desire("r0", "avoid", odom0.tick, odom0.t, 70, "IDLE", epoch=odom0.epoch)
    # a valid command moves the robot: the sample's tick is long past, so that only the
    # mutations (future ticks, foreign epochs, bad fields) reach the simulator as current
    old_cmd = replace(status0.cmd, tick=max(0, status0.cmd.tick - 100))
    samples = {
        keys.odom("r0"): odom0,
        keys.sonar("r0"): sonar0,
        keys.truth("r0"): truth0,
        keys.cmd("r0"): old_cmd,
        keys.desire("r0", "avoid"): desire0,
        keys.desire("r0", "x" * 200): desire0,
        keys.desire("r0", "wander"): desire0,
        keys.arbiter_status("r0"): status0,
        keys.clock(): clock0,
        keys.map_pose("r0"): None,
        keys.map_points("r0"): None,
        keys.map_lines("r0"): None,
        keys.odom("r7"): odom0,
        keys.cmd("r7"): old_cmd,
        f"{keys.ns}/{'q' * 300}/cmd": status0.cmd,
    }
    queries = [
        (keys.sim_control(), SimControl(op="status")),
        (keys.supervisor(), SupervisorRequest(op="list")),
        (keys.world(), None),
        (keys.robot_info("r0"), None),
        (keys.map_snapshot("r0"), None),
    ]
    pubs = {k: bus.publisher(s, k) for k in samples}
    counts = {"sent": 0, "asked": 0, "unanswered": 0}
    silent: list = []  # queryables that gave no answer

    def blast(n: int) -> None:
        for i in range(n):
            key = rng.choice(list(samples))
            sample = samples[key]
            roll = rng.random()
            if roll < 0.25 or sample is None:
                payload = random_bytes(rng)
            elif roll < 0.97:
                payload = mutate(sample)
            else:
                payload = os.urandom(rng.choice([70 << 10, 1 << 20, 3 << 20]))  # oversized
            pubs[key].put(payload)
            counts["sent"] += 1
            if i % 50 == 0:  # the queryables, with hostile requests
                qkey, good = rng.choice(queries)
                hostile = good is not None and rng.random() < 0.7
                payload = mutate(good) if hostile else random_bytes(rng)
                replies = [
                    r for r in s.get(qkey, payload=payload, timeout=15.0) if r.ok is not None
                ]
                counts["asked"] += 1
                if not replies:
                    counts["unanswered"] += 1
                    silent.append(qkey.rsplit("/", 2)[-2:])
            if i % 2000 == 0:
                time.sleep(0.2)

    # Round 1 warms up what every process pays once (Zenoh's first query replies and large
    # payloads cost a queryable some tens of MB once: docs/reliability.md); round 2 is measured.
    blast(WARM_UP)
    time.sleep(1.0)
    rss0 = {name: rss_mb(pid) for name, pid in pids.items()}
    blast(MESSAGES)
    time.sleep(1.0)
    rss1 = {name: rss_mb(pid) for name, pid in pids.items()}
    blast(MESSAGES)  # round 3: a leak would grow again; a one-off step does not
    sent, asked, unanswered = counts["sent"], counts["asked"], counts["unanswered"]
    hostile_requests = [
        SupervisorRequest(op="start", name="avoid." + "r" * 300),
        SupervisorRequest(op="start", name="avoid./../../../../outside"),
        SupervisorRequest(op="start", name="wander.r7"),
        SupervisorRequest(op="start", name="nosuch"),
        SupervisorRequest(op="kill", name="x" * 60),
        SupervisorRequest(op="swap", name="avoid", impl="rm -rf /"),
        SupervisorRequest(op="o" * 4000),
    ]
    for req in hostile_requests:
        replies = bus.request(s, keys.supervisor(), req, SupervisorReply, timeout=10)
        assert replies and not replies[0].ok, (req, replies)
        sent += 1
    far = {"type": "SimControl", "op": "teleport", "robot": "r0", "x": 1e200, "y": 0.0}
    for payload in (
        msgpack.packb(far),  # the codec refuses it: no SimControl can carry it
        encode(SimControl(op="teleport", robot="r0", x=-50.0, y=-50.0)),
        encode(SimControl(op="o" * 4000)),
        encode(SimControl(op="teleport", robot="r" * 60)),
    ):
        replies = [r for r in s.get(keys.sim_control(), payload=payload, timeout=10) if r.ok]
        assert replies and not decode(replies[0].ok.payload.to_bytes(), Reply).ok, payload[:80]
        sent += 1
    tokens = [
        s.liveliness().declare_token(keys.alive_behaviour("r0", f"ghost{i}")) for i in range(100)
    ]
    time.sleep(1.0)
    for t in tokens:
        t.undeclare()
    assert sent >= 2 * MESSAGES + WARM_UP
    assert unanswered == 0, f"{unanswered} of {asked} hostile requests got no answer: {silent}"
    # "logs/avoid./../../../../outside.log" would land four folders above the log folder
    outside = stack.log_path.parent.parent.parent / "outside.log"
    assert not outside.exists(), f"a request name became a path: {outside}"

    # nothing died or restarted; the robot did not move
    time.sleep(2.0)
    after = stack.rows()
    assert {n: r.pid for n, r in after.items()} == pids, "a service died or was restarted"
    assert all(r.restarts == 0 and r.state == "running" for r in after.values()), after
    truth1 = newest(s, keys.truth("r0"), Truth)
    assert truth1 is not None and truth1.tick > truth0.tick, "the simulation stopped"
    moved = math.hypot(truth1.x - truth0.x, truth1.y - truth0.y)
    assert moved < 0.005 and abs(truth1.theta - truth0.theta) < 0.01, (truth0, truth1)

    # memory stayed bounded
    rss2 = {n: rss_mb(pid) for n, pid in pids.items()}
    growth = {n: rss1[n] - rss0[n] for n in pids}
    again = {n: rss2[n] - rss1[n] for n in pids}
    print("RSS over round 1 (warm-up), MB:", {n: round(rss0[n] - rss_start[n], 1) for n in pids})
    print("RSS over round 2, MB:", {n: round(g, 1) for n, g in growth.items()})
    print("RSS over round 3, MB:", {n: round(g, 1) for n, g in again.items()})
    assert max(growth.values()) < RSS_BOUND_MB, growth
    assert max(again.values()) < LEAK_BOUND_MB, again

    # every service answers a valid request
    status = bus.request(s, keys.sim_control(), SimControl(op="status"), Reply, timeout=5)
    assert status and status[0].ok and "rejected=" in status[0].message
    assert bus.fetch(s, keys.world(), WorldInfo) is not None
    assert bus.fetch(s, keys.robot_info("r0"), RobotInfo) is not None
    assert bus.fetch(s, keys.map_snapshot("r0"), MapSnapshot) is not None
    fresh = newest(s, keys.arbiter_status("r0"), ArbiterStatus)
    assert fresh is not None and fresh.epoch == odom0.epoch
    assert any(b.name == "avoid" and b.answered for b in fresh.behaviours), fresh
    assert len(fresh.behaviours) <= 32
    url = f"http://127.0.0.1:{stack.viewer_port}/"
    with urllib.request.urlopen(url, timeout=5) as page:
        assert page.status == 200
