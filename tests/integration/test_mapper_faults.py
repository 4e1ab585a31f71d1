"""The mapper under faults, over real processes and a real router (lock-step simulator on the
octagon, the mapper, and the octagon test's controller that drives circles):

- its map outlives it: SIGKILL while the simulation runs, start it again with the same
  ``--store``, and the snapshot holds every point it had published (at most the batch being
  written is lost); the same after a kill while paused, and with a torn record at the end;
- hostile odometry and sonar on its own keys (a far-future tick, four +-200 m wheel jumps,
  5,000 future-tick sweeps) neither move its pose nor grow its grid or its memory, and are
  counted.
Found on the landed main: 10,160 points -> 460 after a restart; one future Odom sent dead
reckoning to the start pose; four wheel jumps grew the grid to 6,743 x 7,175 cells (+110 MB);
5,000 future-tick sweeps leaked 14 MB.
"""

from __future__ import annotations

import math
import re
import time

import pytest
from brooks.services.mapper.store import MapStore

from brooks import bus
from brooks.messages import Odom, Reply, SimControl, Sonar
from tests.conftest import wait_for
from tests.integration.test_mapper_octagon import Driver, snapshot

BATCH = 5  # the mapper's default points per batch
FOREVER = 10**9  # the driver's ticks: circle until the test ends


def start_stack(services, router, client, *mapper_args):
    services.start("sim", "sim", "--mode", "lockstep", "--map", "octagon", "--seed", "1")
    mapper = services.start("mapper", "mapper", "--robot", "r0", *mapper_args)
    wait_for(
        lambda: {"sim", "mapper.r0"} <= bus.alive_names(client, router.keys.alive_all()),
        timeout=30,
        what="sim and mapper tokens",
    )
    driver = Driver(client, router.keys, FOREVER)
    wait_for(
        lambda: "test" in bus.alive_names(client, router.keys.alive_controllers("r0")),
        timeout=10,
        what="the test's controller token",
    )
    return mapper, driver


def sim(client, router, op: str) -> None:
    [reply] = bus.request(client, router.keys.sim_control(), SimControl(op=op), Reply)
    assert reply.ok, reply.message


def restart(services, router, client, old, *args):
    """SIGKILL ``old`` (if alive) and start a new mapper; returns it once its token is up."""
    old.kill()
    wait_for(
        lambda: "mapper.r0" not in bus.alive_names(client, router.keys.alive_all()),
        timeout=10,
        what="the killed mapper's token to go",
    )
    new = services.start("mapper", "mapper", "--robot", "r0", *args)
    wait_for(
        lambda: "mapper.r0" in bus.alive_names(client, router.keys.alive_all()),
        timeout=30,
        what="the new mapper's token",
    )
    return new


def published(driver) -> list[float]:
    driver.pump()
    return [v for b in driver.points for v in b.xy]


@pytest.mark.timeout(240)
def test_a_killed_mapper_comes_back_with_its_map(services, router, client, tmp_path):
    store = tmp_path / "no" / "such" / "dir" / "mapper.r0.map"  # created by the mapper
    args = ("--store", str(store))
    mapper, driver = start_stack(services, router, client, *args)
    try:
        sim(client, router, "resume")
        wait_for(lambda: len(published(driver)) >= 2 * 400, timeout=120, what="400 points")

        # 1. SIGKILL while the simulation runs
        mapper.kill()
        time.sleep(0.5)  # what was on the wire arrives
        before = published(driver)
        stored = MapStore(store, "r0")._parse(store.read_bytes())[0]  # read only
        assert [b.seq for b in stored] == list(range(len(stored)))
        assert len(stored) >= len(driver.points)  # on disk before it was published
        mapper = restart(services, router, client, mapper, *args)
        snap = snapshot(client, router.keys)
        print(f"killed running: {len(before) // 2} points published, {len(snap.xy) // 2} back")
        assert snap.xy[: len(before)] == before  # every published point, in order
        assert "joined at tick" in mapper.log_text()
        new = wait_for(
            lambda: [b for b in (driver.pump(), driver.points)[1] if b.seq >= len(stored)],
            timeout=60,
            what="batches from the restarted mapper",
        )
        assert new[0].seq == len(stored)  # numbering goes on after the stored batches

        # 2. SIGKILL while paused, the mapper caught up: nothing at all may be lost
        sim(client, router, "pause")
        end = wait_for(lambda: max(driver.truth, default=0), what="a tick")
        time.sleep(0.3)
        end = max(driver.truth)
        catch_up(driver, end)
        held = snapshot(client, router.keys)
        assert len(held.xy) > len(snap.xy)
        mapper = restart(services, router, client, mapper, *args)
        again = snapshot(client, router.keys)
        print(f"killed paused: {len(held.xy) // 2} points before, {len(again.xy) // 2} after")
        assert len(again.xy) >= len(held.xy) - 2 * BATCH  # the acceptance bound
        assert again.xy == held.xy  # measured: all of them
        assert again.seq == held.seq and again.lines

        # 3. a torn last record (a kill in the middle of a write) is ignored and reported
        mapper.kill()
        with open(store, "ab") as f:
            f.write(b"\x00\x00\x01\x00torn")
        mapper = restart(services, router, client, mapper, *args)
        torn = snapshot(client, router.keys)
        assert torn.xy == held.xy
        assert "torn last record" in mapper.log_text() and str(store) in mapper.log_text()
    finally:
        driver.close()


def catch_up(driver: Driver, tick: int, what: str = "the mapper to catch up") -> None:
    """Wait (60 s at most) until the mapper has published its pose of ``tick``."""
    wait_for(
        lambda: (driver.pump(), max(driver.pose, default=-1) >= tick)[1], timeout=60, what=what
    )


def rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return int(re.search(r"VmRSS:\s+(\d+) kB", f.read()).group(1))


def attack(odom_pub, sonar_pub, last: Odom) -> None:
    """A far-future Odom, four +-200 m wheel jumps at the next ticks and 5,000 future-tick sweeps,
    all of ``last``'s run. The mapper's gate believes anything after a second with nothing
    admitted (a paused simulation); a repeat of the real ``last`` (refused as a duplicate, but
    admitted by the gate) before each part keeps it on the real run: 21 repeats in all."""

    def forged(tick, jump=0.0):
        extra = round(jump * 10_000)  # ticks: more than any robot's ticks per metre
        return Odom(
            "r0", tick, tick * 0.1, 6.0, 3.35, 0.0, 0.0, 0.0,
            last.left_ticks + extra, last.right_ticks - extra, False, last.epoch,
        )  # fmt: skip

    bus.put(odom_pub, last)
    bus.put(odom_pub, forged(last.tick + 10**6))
    for k, jump in enumerate((200.0, -200.0, 200.0, -200.0)):
        bus.put(odom_pub, forged(last.tick + 1 + k, jump))
    ranges = [0.5] * 16
    for k in range(5000):
        if k % 250 == 0:
            bus.put(odom_pub, last)
        bus.put(sonar_pub, Sonar("r0", last.tick + 10**6 + k, 0.0, ranges, 5.0, last.epoch))


ROUNDS = 4
"""Attacks in the hostile test. Its RSS check needs several: one burst can raise the mapper's
RSS by up to 12.7 MB for good (measured, paused), a leak grows it every round."""
LEAK_KB = 14_000
"""What the leak that test was written for added per round (5,000 future sweeps kept), kB."""


@pytest.mark.timeout(300)
def test_hostile_odometry_and_sonar_neither_move_nor_grow_the_mapper(services, router, client):
    """``ROUNDS`` rounds of ``attack``, each between two real ticks of a paused lock-step run and
    followed by 100 real ticks. RSS is read with the run paused and the mapper caught up, before
    each round and after the last. A burst raises RSS in occasional steps (what the allocator
    keeps of a burst queued in the inbox, 5,000 decoded sweeps); a leak grows it every round."""
    mapper, driver = start_stack(services, router, client)
    keys = router.keys
    odoms = bus.Inbox(Odom, name="odoms")
    sub = client.declare_subscriber(keys.odom("r0"), odoms)
    odom_pub = bus.publisher(client, keys.odom("r0"))
    sonar_pub = bus.publisher(client, keys.sonar("r0"))
    rss, attacked = [], []
    try:
        sim(client, router, "resume")
        wait_for(lambda: max(driver.truth, default=0) > 150, timeout=60, what="tick 150")
        for _ in range(ROUNDS):
            sim(client, router, "pause")  # the attack lands between two known ticks
            time.sleep(0.2)
            last = odoms.drain()[-1][1]
            catch_up(driver, last.tick)
            rss.append(rss_kb(mapper.pid))
            attack(odom_pub, sonar_pub, last)
            attacked.append(last.tick)
            sim(client, router, "resume")
            catch_up(driver, last.tick + 100, "100 more poses")
        sim(client, router, "pause")
        time.sleep(0.2)
        catch_up(driver, odoms.drain()[-1][1].tick)
        rss.append(rss_kb(mapper.pid))
    finally:
        driver.close()
        sub.undeclare()
    ticks = sorted(t for t in driver.pose if t >= attacked[0] - 5)
    assert ticks == list(range(ticks[0], ticks[-1] + 1))  # a pose every tick, none forged
    steps = [
        math.hypot(driver.pose[b].x - driver.pose[a].x, driver.pose[b].y - driver.pose[a].y)
        for a, b in zip(ticks, ticks[1:], strict=False)
    ]
    assert max(steps) < 0.1  # 0.4 m/s: 0.04 m a tick; no jump to the start or by 200 m
    truth = driver.truth[ticks[-1]]
    pose = driver.pose[ticks[-1]]
    assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 0.2
    growth = [b - a for a, b in zip(rss, rss[1:], strict=False)]
    print(f"mapper RSS before each round and after the last: {rss} kB, growth {growth} kB")
    # A leak adds LEAK_KB every round (the grid's +-200 m jumps added 110 MB at once); a burst
    # raises the mapper's RSS in steps, now and then (measured: up to 11.8 MB in one round, most
    # rounds < 1 MB). So: after the first, some round must add under half a leak (the leak
    # adds a whole one to every round), and all rounds together under half of what it adds.
    assert min(growth[1:]) < LEAK_KB / 2
    assert rss[-1] - rss[0] < ROUNDS * LEAK_KB / 2
    mapper.stop()
    log = mapper.log_text()
    m = re.search(r"grid (\d+)x(\d+) cells", log)
    assert m and int(m.group(1)) * int(m.group(2)) < 500_000, m  # octagon: 12 m, ~440x440
    print(re.search(r"mapper stopping: .*", log).group(0))
    counts = f"(ahead {ROUNDS * 5001}, duplicate {ROUNDS * 21}, implausible {ROUNDS * 4})"
    assert counts in log, log[-2000:]
    assert "rejected message #1 on" in log  # the Inbox logs the refusals (clipped)


@pytest.mark.timeout(240)
def test_a_reset_restarts_dead_reckoning_and_keeps_the_map(services, router, client):
    """The landed main dropped every tick at or below the last one after a reset; now the new
    epoch is a new run: the pose is the start pose at the new tick 0, poses and batches carry
    the new epoch, the map keeps its points and goes on numbering batches."""
    mapper, driver = start_stack(services, router, client)
    try:
        sim(client, router, "resume")
        wait_for(lambda: len(published(driver)) >= 2 * 200, timeout=120, what="200 points")
        sim(client, router, "pause")
        time.sleep(0.2)
        end = max(driver.truth)
        catch_up(driver, end)
        old = driver.pose[end]
        held = snapshot(client, router.keys)
        last_seq = driver.points[-1].seq
        driver.pose.clear()
        sim(client, router, "reset")
        sim(client, router, "resume")
        wait_for(
            lambda: (driver.pump(), 100 in driver.pose and driver.pose[100].epoch != old.epoch)[1],
            timeout=60,
            what="100 poses of the new run",
        )
        first = driver.pose[0]
        new = [b for b in driver.points if b.seq > last_seq]
        after = snapshot(client, router.keys)
    finally:
        driver.close()
    assert first.epoch != old.epoch and (first.x, first.y) == pytest.approx((6.0, 3.35), abs=0.01)
    ticks = sorted(t for t, p in driver.pose.items() if p.epoch == first.epoch)
    assert ticks[:101] == list(range(101))  # a pose every tick from the new tick 0
    assert new and new[0].seq == last_seq + 1 and all(b.epoch == first.epoch for b in new)
    assert after.xy[: len(held.xy)] == held.xy and after.epoch == first.epoch
    assert "new run (epoch" in mapper.log_text()
