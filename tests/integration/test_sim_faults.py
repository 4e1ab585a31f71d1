"""The simulator under faults, as its own process on a real router: run epochs, resets in
lock-step, hostile control requests and commands, refused teleports; plus one in-process
SimNode on the real router for a publish that fails.

Every "nothing moved" check is paired with the same input made valid, which does move the
robot, so a check that cannot fail would show.
"""

from __future__ import annotations

import math
import threading
import time

import msgpack
import pytest
from brooks.services.sim.options import SimOptions
from brooks.services.sim.service import SimNode
from brooks.services.sim.simulator import Simulator

from brooks import bus
from brooks.codec import DecodeError, decode, encode
from brooks.mapfile import load_map
from brooks.messages import Clock, Command, Reply, Truth
from brooks.ticks import AHEAD
from tests.conftest import wait_for
from tests.integration.test_sim import Watcher, control, start_sim

HOME = (1.5, 3.0)  # the arena's RobotHome, m


def status(client, router) -> dict[str, str]:
    return dict(kv.split("=", 1) for kv in control(client, router, "status").message.split())


def cmd(truth: Truth, v: float, **kw) -> Command:
    """The command answering ``truth`` (its tick and epoch), with ``kw`` overriding fields."""
    fields = dict(robot="r0", tick=truth.tick, t=truth.tick * 0.1, v=v, epoch=truth.epoch)
    fields.update(kw)
    return Command(**fields)


def raw_request(client, key: str, payload: bytes) -> list[bytes]:
    """Every reply's payload to one request of raw bytes (no encoding by us)."""
    return [
        r.ok.payload.to_bytes()
        for r in client.get(key, payload=payload, timeout=5.0)
        if r.ok is not None
    ]


@pytest.mark.timeout(90)
def test_commands_of_another_epoch_or_tick_do_not_move_the_robot(router, client, services):
    child = start_sim(services, router, client, "--map", "arena", "--speed", "2")
    w = Watcher(client, router.keys)
    wait_for(lambda: (t := w.latest()) and t.tick > AHEAD + 10, what=f"tick > {AHEAD + 10}")
    x0 = w.latest().x
    pub = bus.publisher(client, router.keys.cmd("r0"))
    sent = 0
    for _ in range(20):  # 1 s wall, 20 ticks at speed 2: four forgeries of each
        tr = w.latest()
        for forged in (
            cmd(tr, 0.5, epoch=tr.epoch + 1),  # another run
            cmd(tr, 0.5, epoch=0),  # a client that never heard of epochs
            cmd(tr, 0.5, tick=tr.tick + 30),  # from the future (1.5 s ahead of what we saw)
            cmd(tr, 0.5, tick=tr.tick - AHEAD - 3),  # too old to answer anything now
        ):
            bus.put(pub, forged)
            sent += 1
        time.sleep(0.05)
    time.sleep(0.5)  # every forgery has reached a step
    assert child.alive()
    tr = w.latest()
    assert tr.x == x0 and tr.v == 0.0
    fields = status(client, router)
    assert int(fields["stale"]) == sent and fields["epoch"] == str(tr.epoch)
    for _ in range(10):  # the same commands with the right epoch and tick do drive
        bus.put(pub, cmd(w.latest(), 0.5))
        time.sleep(0.05)
    wait_for(lambda: w.latest().x > x0 + 0.02, what="the robot driving on valid commands")


@pytest.mark.timeout(120)
def test_lockstep_reset_starts_a_new_epoch_answered_within_one_tick(router, client, services):
    keys = router.keys
    token = client.liveliness().declare_token(keys.alive_controller("r0", "test"))
    # a long lock-step timeout: a tick stepped without our answer would take 30 s
    start_sim(
        services, router, client, "--map", "arena", "--mode", "lockstep", "--seed", "2",
        "--lockstep-timeout", "30",
    )  # fmt: skip
    w = Watcher(client, keys)
    pub = bus.publisher(client, keys.cmd("r0"))
    time.sleep(0.5)  # let the simulator see our controller token
    assert control(client, router, "resume").ok
    first = wait_for(lambda: w.poll().truth.get(0), what="tick 0")
    old = first.epoch
    assert w.sonar[0].epoch == old and w.clock[-1].epoch == old
    time.sleep(0.5)
    assert max(w.poll().truth) == 0  # it waits for us: our token is seen
    for k in range(10):
        tr = wait_for(lambda k=k: w.poll().truth.get(k), timeout=10, what=f"tick {k}")
        assert tr.epoch == old
        bus.put(pub, cmd(tr, 0.5))
    moved = wait_for(lambda: w.poll().truth.get(10), timeout=10, what="tick 10")
    assert moved.x > HOME[0] + 0.05  # it drove on our commands

    new_truth = {}
    sonar_epochs = set()

    def newest_run():
        w.poll()
        for tr in list(w.truth.values()):
            if tr.epoch != old:
                new_truth[tr.tick] = tr
        sonar_epochs.update(s.epoch for s in w.sonar.values())
        return new_truth.get(0)

    w.truth.clear()
    w.sonar.clear()
    t_reset = time.monotonic()
    assert control(client, router, "reset").ok
    zero = wait_for(newest_run, timeout=10, what="tick 0 of the new epoch")
    t_zero = time.monotonic()
    assert zero.epoch != old and zero.tick == 0
    assert (zero.x, zero.y, zero.v) == pytest.approx((*HOME, 0.0))  # start pose, at rest
    clock = wait_for(
        lambda: [c for c in w.poll().clock if c.epoch == zero.epoch], what="the new clock"
    )
    assert clock[-1].tick == 0 and not clock[-1].paused

    # the old run's answer to tick 10, and an old-epoch answer to tick 0: neither steps
    bus.put(pub, cmd(moved, 0.5))
    bus.put(pub, cmd(zero, 0.5, epoch=old))
    time.sleep(1.0)
    newest_run()
    assert set(new_truth) == {0}, "a command of the old run was taken"
    assert int(status(client, router)["stale"]) >= 2

    t_answer = time.monotonic()
    bus.put(pub, cmd(zero, 0.5))  # the new run's answer: tick 1 follows at once
    one = wait_for(lambda: (newest_run(), new_truth.get(1))[1], timeout=10, what="tick 1")
    t_one = time.monotonic()
    assert one.epoch == zero.epoch and one.v > 0.0  # stepped on our command, not a timeout
    assert sonar_epochs == {zero.epoch}  # the sonar carries the new epoch too
    print(
        f"reset -> new tick 0: {t_zero - t_reset:.3f} s; answer -> tick 1: {t_one - t_answer:.3f} s"
    )
    assert t_one - t_answer < 5.0  # the 30 s timeout did not step it
    token.undeclare()


@pytest.mark.timeout(120)
def test_lockstep_reset_while_paused_publishes_tick_0_and_stays_paused(router, client, services):
    keys = router.keys
    token = client.liveliness().declare_token(keys.alive_controller("r0", "test"))
    start_sim(services, router, client, "--map", "arena", "--mode", "lockstep")
    w = Watcher(client, keys)
    pub = bus.publisher(client, keys.cmd("r0"))
    time.sleep(0.5)
    assert control(client, router, "resume").ok
    tr = wait_for(lambda: w.poll().truth.get(0), what="tick 0")
    old = tr.epoch
    assert control(client, router, "pause").ok
    assert control(client, router, "reset").ok
    zero = wait_for(
        lambda: next((t for t in w.poll().truth.values() if t.epoch != old), None),
        what="the new epoch's tick 0 while paused",
    )
    assert zero.tick == 0
    assert "paused=True" in control(client, router, "status").message
    bus.put(pub, cmd(zero, 0.5))  # answered while paused: nothing steps
    time.sleep(0.5)
    assert not [t for t in w.poll().truth.values() if t.epoch == zero.epoch and t.tick > 0]
    assert control(client, router, "resume").ok
    one = wait_for(
        lambda: next((t for t in w.poll().truth.values() if t.epoch == zero.epoch and t.tick), 0),
        timeout=10,
        what="tick 1 after resume",
    )
    assert one.tick == 1 and one.v > 0.0
    token.undeclare()


@pytest.mark.timeout(90)
def test_realtime_reset_never_drives_on_the_old_runs_commands(router, client, services):
    start_sim(services, router, client, "--map", "arena", "--speed", "2")
    w = Watcher(client, router.keys)
    wait_for(lambda: w.latest(), what="truth")
    pub = bus.publisher(client, router.keys.cmd("r0"))
    for _ in range(10):
        bus.put(pub, cmd(w.latest(), 0.5))
        time.sleep(0.05)
    driving = wait_for(lambda: (t := w.latest()) and t.v > 0.1 and t, what="driving")
    old = driving.epoch
    assert control(client, router, "reset").ok
    zero = wait_for(
        lambda: next((t for t in w.poll().truth.values() if t.epoch != old), None),
        what="the new epoch",
    )
    assert zero.tick == 0 and (zero.x, zero.y, zero.v) == pytest.approx((*HOME, 0.0))
    for _ in range(20):  # a controller that has not seen the reset goes on answering the old run
        last = w.latest()
        bus.put(pub, cmd(last, 0.5, epoch=old, tick=max(last.tick, driving.tick)))
        time.sleep(0.05)
    time.sleep(0.3)
    tr = w.latest()
    assert tr.epoch == zero.epoch and tr.tick > 5
    assert (tr.x, tr.y, tr.v) == pytest.approx((*HOME, 0.0))  # never moved on them
    assert int(status(client, router)["stale"]) >= 20
    for _ in range(10):  # the new run's commands drive
        bus.put(pub, cmd(w.latest(), 0.5))
        time.sleep(0.05)
    wait_for(lambda: w.latest().x > HOME[0] + 0.02, what="driving in the new run")


HOSTILE = {
    "type tag of 5,000 characters": msgpack.packb({"type": "S" * 5000, "op": "status"}),
    "op of 4,000 characters": msgpack.packb({"type": "SimControl", "op": "o" * 4000}),
    "op of 5,000 characters": msgpack.packb({"type": "SimControl", "op": "o" * 5000}),
    "robot of 300 characters": msgpack.packb(
        {"type": "SimControl", "op": "teleport", "robot": "r" * 300}
    ),
    "NaN teleport": msgpack.packb({"type": "SimControl", "op": "teleport", "x": math.nan}),
    "teleport to 1e200": msgpack.packb(
        {"type": "SimControl", "op": "teleport", "robot": "r0", "x": 1e200, "y": 1.0}
    ),
    "unknown field": msgpack.packb({"type": "SimControl", "op": "status", "evil": 1}),
    "op not a string": msgpack.packb({"type": "SimControl", "op": 5}),
    "another message": encode(Reply(ok=True, message="pause")),
    "not a map": msgpack.packb([1, 2, 3]),
    "not msgpack": b"\xc1\xff\x00garbage",
    "1 MB": b"\x00" * 1_000_000,
    "empty": b"",
    "teleport to x = 2**63": msgpack.packb(
        {"type": "SimControl", "op": "teleport", "robot": "r0", "x": 2**63}
    ),
}


@pytest.mark.timeout(90)
def test_hostile_control_requests_are_answered_and_the_sim_survives(router, client, services):
    child = start_sim(services, router, client, "--map", "arena", "--mode", "lockstep")
    assert control(client, router, "status").ok
    for what, payload in HOSTILE.items():
        replies = raw_request(client, router.keys.sim_control(), payload)
        assert len(replies) == 1, f"{what}: {len(replies)} replies"
        reply = decode(replies[0], Reply)
        assert not reply.ok, f"{what}: accepted"
        assert 0 < len(reply.message) <= 300, f"{what}: reply of {len(reply.message)} chars"
        assert child.alive(), f"{what} killed the simulator"
    fields = status(client, router)  # still answers, and counted what it refused
    assert int(fields["bad_requests"]) == len(HOSTILE) - 1  # the 4,000-char op decodes, then fails
    assert fields["tick"] == "0" and fields["paused"] == "True"
    log = child.log_path.read_text()
    assert max(len(line) for line in log.splitlines()) < 1000  # no 5,000-char line in the log


@pytest.mark.timeout(90)
def test_teleports_outside_the_world_or_into_obstacles_are_refused(router, client, services):
    start_sim(services, router, client, "--map", "arena", "--speed", "2")
    w = Watcher(client, router.keys)
    wait_for(lambda: w.latest(), what="truth")
    refused = {
        "x = 1e12": dict(x=1e12, y=3.0),  # 1e200 cannot even be sent: the codec's bound
        "(-50, -50)": dict(x=-50.0, y=-50.0),
        "into the east wall": dict(x=8.0, y=3.0),
        "0.1 m from the east wall": dict(x=7.9, y=3.0),
        "onto the box's south face": dict(x=5.0, y=2.5),
    }
    for what, pose in refused.items():
        reply = control(client, router, "teleport", robot="r0", **pose)
        assert not reply.ok, f"teleport {what} accepted"
        assert "teleport refused" in reply.message and len(reply.message) < 200
    assert "outside the world" in control(client, router, "teleport", robot="r0", x=-50.0).message
    assert "overlaps an obstacle" in control(client, router, "teleport", robot="r0", x=8.0).message
    time.sleep(0.3)
    tr = w.latest()
    assert (tr.x, tr.y) == pytest.approx(HOME) and not tr.collided  # nothing moved
    reply = control(client, router, "teleport", robot="r0", x=3.0, y=1.5, theta=1.0)
    assert reply.ok  # a free pose is taken
    moved = wait_for(lambda: (t := w.latest()) and t.x == 3.0 and t, what="the teleported truth")
    assert math.isfinite(moved.clearance) and moved.clearance > 0.0


@pytest.mark.timeout(90)
def test_hostile_commands_are_counted_and_never_move_the_robot(router, client, services):
    child = start_sim(services, router, client, "--map", "arena", "--speed", "2")
    w = Watcher(client, router.keys)
    wait_for(lambda: w.latest(), what="truth")
    x0 = w.latest().x
    ns = router.keys.ns
    odd = [f"{ns}/{'q' * 300}/cmd", f"{ns}/r0x/cmd", f"{ns}/R0/cmd", f"{ns}/r00/cmd"]
    odd_pubs = [bus.publisher(client, k) for k in odd]
    r0 = bus.publisher(client, router.keys.cmd("r0"))
    oversize = msgpack.packb(
        {"type": "Command", "robot": "r0", "tick": 0, "t": 0.0, "v": 0.5, "source": "s" * 70_000}
    )
    rounds = 5
    for _ in range(rounds):
        tr = w.latest()
        for p in odd_pubs:  # a valid, current command, on a key that is no robot's
            bus.put(p, cmd(tr, 0.5))
        bus.put(r0, cmd(tr, 0.5, robot="r1"))  # names another robot than its key
        r0.put(oversize)
        time.sleep(0.1)
    time.sleep(0.5)
    assert child.alive()
    tr = w.latest()
    assert tr.x == x0 and tr.v == 0.0
    fields = status(client, router)
    assert int(fields["ignored"]) == rounds * len(odd)
    assert int(fields["rejected"]) == rounds * 2
    for _ in range(10):
        bus.put(r0, cmd(w.latest(), 0.5))
        time.sleep(0.05)
    wait_for(lambda: w.latest().x > x0 + 0.02, what="the robot driving on valid commands")


@pytest.mark.timeout(60)
def test_a_robot_whose_messages_fail_does_not_stop_the_others(router, client):
    """In process, on the real router: r0's Truth raises; r1's messages and the clock still go
    out, and the failure is counted."""
    got: dict[str, list] = {"r0": [], "r1": [], "clock": []}
    lock = threading.Lock()

    def collect(sample):
        try:
            msg = decode(sample.payload.to_bytes())
        except DecodeError:
            return
        name = "clock" if isinstance(msg, Clock) else msg.robot
        with lock:
            got[name].append(type(msg))

    keys = router.keys
    subs = [client.declare_subscriber(f"{keys.ns}/**", collect)]
    sim = Simulator(load_map("arena"), SimOptions(robots=2).sim_config())
    svc = SimNode(client, keys, sim, SimOptions(robots=2, mode="lockstep"))

    def broken(_robot):
        raise ValueError("x" * 5000)

    def published(what: str):
        svc.publish()
        return wait_for(lambda: got["clock"], timeout=0.5, what=what)

    try:
        svc.sim.truth = lambda r: broken(r) if r == "r0" else Simulator.truth(sim, r)
        calls = 0
        while True:  # until the subscriber has reached the router
            calls += 1
            try:
                published("the first clock")
                break
            except AssertionError:
                assert calls < 40, "no clock in 20 s"
        time.sleep(0.2)
        with lock:
            for v in got.values():
                v.clear()
        published("the clock")  # one tick, everything subscribed
        wait_for(lambda: len(got["r1"]) >= 3, what="r1's three messages")
        time.sleep(0.2)
        with lock:
            assert sorted(t.__name__ for t in got["r1"]) == ["Odom", "Sonar", "Truth"]
            assert sorted(t.__name__ for t in got["r0"]) == ["Odom", "Sonar"]  # before the failure
            assert len(got["clock"]) == 1
        assert svc.publish_errors == calls + 1
        assert f"publish_errors={calls + 1}" in svc.status()
    finally:
        svc.close()
        for s in subs:
            s.undeclare()
