"""The simulator as its own process on a real router: sensors, watchdog, bad input, lock-step."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import msgpack
import pytest

from brooks import bus
from brooks.codec import encode
from brooks.messages import Clock, Command, Reply, RobotInfo, SimControl, Sonar, Truth, WorldInfo
from brooks.robots import SONAR_RING
from tests.conftest import corpus_map, wait_for

FRONT_X = SONAR_RING[3][0]


class Watcher:
    """Collects the simulator's truth, sonar and clock for r0 by tick."""

    def __init__(self, session, keys, robot="r0"):
        self.truth, self.sonar, self.clock = {}, {}, []
        self._inbox = bus.Inbox((Truth, Sonar, Clock), name="test")
        self._subs = [
            session.declare_subscriber(k, self._inbox)
            for k in (keys.truth(robot), keys.sonar(robot), keys.clock())
        ]

    def poll(self):
        for _, msg in self._inbox.drain():
            if isinstance(msg, Truth):
                self.truth[msg.tick] = msg
            elif isinstance(msg, Sonar):
                self.sonar[msg.tick] = msg
            else:
                self.clock.append(msg)
        return self

    def latest(self):
        self.poll()
        return self.truth[max(self.truth)] if self.truth else None


def control(client, router, op, **kw) -> Reply:
    (reply,) = wait_for(
        lambda: bus.request(client, router.keys.sim_control(), SimControl(op=op, **kw), Reply),
        what=f"sim control {op}",
    )
    return reply


def start_sim(services, router, client, *args):
    child = services.start("sim", "sim", *args)
    wait_for(lambda: bus.alive_names(client, router.keys.alive("sim")), what="sim alive")
    return child


def command(pub, answering: Truth, v, rot_vel=None, robot="r0"):
    """Send the command that answers the tick (and run epoch) of ``answering``."""
    k = answering.tick
    bus.put(
        pub,
        Command(robot=robot, tick=k, t=k * 0.1, v=v, rot_vel=rot_vel, epoch=answering.epoch),
    )


@pytest.mark.timeout(60)
def test_sensors_agree_with_geometry_while_driving(router, client, services):
    # Arena east wall at x = 8 m; the robot starts 1 m from it, facing it.
    start_sim(services, router, client, "--map", "arena", "--start", "7.0,3.0,0", "--seed", "1")
    w = Watcher(client, router.keys)
    wait_for(lambda: w.poll().sonar, what="sonar")
    first = w.sonar[min(w.sonar)]
    for i in (3, 4):
        assert first.ranges[i] == pytest.approx(1.0 - FRONT_X, abs=0.05)
    pub = bus.publisher(client, router.keys.cmd("r0"))
    odom_inbox = bus.Inbox(name="odom")
    sub = client.declare_subscriber(router.keys.odom("r0"), odom_inbox)
    for _ in range(15):  # back away at 0.3 m/s for 1.5 s
        command(pub, w.latest(), -0.3)
        time.sleep(0.1)
    wait_for(lambda: w.latest().x < 6.8, what="robot backing up")
    time.sleep(0.3)
    w.poll()
    tick = max(k for k in w.truth if k in w.sonar)
    tr, so = w.truth[tick], w.sonar[tick]
    assert tr.v < 0 and abs(tr.y - 3.0) < 1e-6
    odoms = {m.tick: m for _, m in odom_inbox.drain()}
    od = odoms[tick]
    assert math.hypot(od.x - tr.x, od.y - tr.y) < 0.02  # 0.75 % of under a metre
    ahead = 8.0 - tr.x - FRONT_X
    assert so.ranges[3] == pytest.approx(ahead, abs=0.05)
    nearest = min(8.0 - tr.x, tr.x - 5.5)  # the east wall or the central box's east face
    assert tr.clearance == pytest.approx(nearest - 0.34, abs=1e-6)
    sub.undeclare()


@pytest.mark.timeout(60)
def test_watchdog_stops_a_robot_whose_client_goes_quiet(router, client, services):
    start_sim(services, router, client, "--map", "arena")
    w = Watcher(client, router.keys)
    pub = bus.publisher(client, router.keys.cmd("r0"))
    wait_for(lambda: w.latest(), what="truth")
    for _ in range(15):
        command(pub, w.latest(), 0.4)
        time.sleep(0.1)
    wait_for(lambda: w.latest() and w.latest().v > 0.3, what="robot moving")
    last_cmd = time.monotonic()  # the last command asked for 0.4 m/s: only the watchdog stops it
    stopped = wait_for(lambda: (t := w.latest()) and t.v == 0.0 and t, what="watchdog stop")
    assert time.monotonic() - last_cmd < 5.0
    x = stopped.x
    time.sleep(0.5)
    assert w.latest().x == pytest.approx(x) and w.latest().tick > stopped.tick


@pytest.mark.timeout(60)
def test_garbage_and_nan_commands_neither_crash_nor_move(router, client, services):
    child = start_sim(services, router, client, "--map", "arena")
    w = Watcher(client, router.keys)
    wait_for(lambda: w.latest(), what="truth")
    x0 = w.latest().x
    pub = bus.publisher(client, router.keys.cmd("r0"))
    nan = msgpack.packb({"type": "Command", "robot": "r0", "tick": 0, "t": 0.0, "v": math.nan})
    huge = msgpack.packb({"type": "Command", "robot": "r0", "tick": 0, "t": 0.0, "v": 1e9})
    both = msgpack.packb(
        {"type": "Command", "robot": "r0", "tick": 0, "t": 0.0, "v": 0.3, "rot_vel": 1e30}
    )
    wrong = encode(Command(robot="r1", tick=0, t=0.0, v=0.5))  # on r0's key, names r1
    for _ in range(10):
        for payload in (b"\x00garbage", b"", nan, huge, both, wrong):
            pub.put(payload)
        time.sleep(0.05)
    other = bus.publisher(client, router.keys.cmd("r9"))  # a robot that does not exist
    bus.put(other, Command(robot="r9", tick=0, t=0.0, v=0.5))
    time.sleep(1.0)
    assert child.alive()
    assert w.latest().x == x0 and w.latest().v == 0.0
    status = control(client, router, "status").message
    fields = dict(kv.split("=") for kv in status.split())
    assert int(fields["rejected"]) == 60 and int(fields["ignored"]) == 1
    child.stop()
    assert "rejected commands 60" in child.log_path.read_text()


def lockstep_trace(router, client, services, seed, ticks=40):
    """Run a lock-step sim, act as r0's controller for ``ticks`` ticks; return its trace."""
    child = start_sim(
        services, router, client, "--map", "arena", "--mode", "lockstep", "--seed", str(seed)
    )
    w = Watcher(client, router.keys)
    pub = bus.publisher(client, router.keys.cmd("r0"))
    time.sleep(0.3)  # let the simulator see our controller token
    assert control(client, router, "resume").ok
    trace = []
    for k in range(ticks):
        wait_for(lambda k=k: k in w.poll().sonar and k in w.truth, timeout=10, what=f"tick {k}")
        tr, so = w.truth[k], w.sonar[k]
        trace.append((tr.x, tr.y, tr.theta, tr.v, tr.w, tuple(so.ranges)))
        command(pub, tr, 0.5, rot_vel=0.6 * math.sin(k / 6.0))
    child.stop()
    return trace


@pytest.mark.timeout(120)
def test_lockstep_runs_with_the_same_seed_are_identical(router, client, services):
    token = client.liveliness().declare_token(router.keys.alive_controller("r0", "test"))
    a = lockstep_trace(router, client, services, seed=7)
    wait_for(lambda: not bus.alive_names(client, router.keys.alive("sim")), what="sim gone")
    b = lockstep_trace(router, client, services, seed=7)
    token.undeclare()
    assert a == b
    assert a[-1][0] > a[0][0] + 0.5  # it really drove
    assert len({row[2] for row in a}) > 10  # and turned


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "name,home",
    [
        ("triangle.map", (5.09, 3.58, 54)),
        ("office.map", (1.0, 1.498, 0)),
        ("ActivMediaLab.map", (7.76, 0.675, 0)),
    ],
)
def test_real_maps_load_and_start_at_robot_home(router, client, services, name, home):
    start_sim(services, router, client, "--map", str(corpus_map(name)), "--mode", "lockstep")
    # a queryable can lag its process's liveliness token by a moment: ask until it answers
    (info,) = wait_for(
        lambda: bus.request(client, router.keys.robot_info("r0"), None, RobotInfo), what="info"
    )
    (world,) = wait_for(lambda: bus.request(client, router.keys.world(), None, WorldInfo))
    x, y, deg = home
    assert (info.start_x, info.start_y) == pytest.approx((x, y))
    assert info.start_theta == pytest.approx(math.radians(deg))
    assert len(world.walls) > 4 * 8 and world.robots == ["r0"] and world.mode == "lockstep"
    w = Watcher(client, router.keys)
    control(client, router, "resume")
    wait_for(lambda: 0 in w.poll().truth, what="tick 0")
    assert (w.truth[0].x, w.truth[0].y) == pytest.approx((x, y))


def test_bad_map_exits_2_with_file_and_line(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("2D-Map\nLINES\n0 0 1000 zero\n")
    proc = subprocess.run(
        [sys.executable, "-m", "brooks", "sim", "--map", str(bad)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert f"{bad}:3:" in proc.stderr


@pytest.mark.timeout(60)
def test_pause_resume_and_teleport(router, client, services):
    start_sim(services, router, client, "--map", "arena", "--speed", "2")
    w = Watcher(client, router.keys)
    wait_for(lambda: w.poll().clock and w.clock[-1].tick > 2, what="ticking")
    assert control(client, router, "pause").ok
    time.sleep(0.2)
    tick = w.poll().clock[-1].tick
    assert w.clock[-1].paused
    time.sleep(0.5)
    assert w.poll().clock[-1].tick == tick  # nothing moves while paused
    reply = control(client, router, "teleport", robot="r0", x=3.0, y=1.5, theta=1.0)
    assert reply.ok
    assert not control(client, router, "teleport", robot="r5", x=1.0).ok
    assert control(client, router, "resume").ok
    wait_for(lambda: (t := w.latest()) and t.tick > tick, what="ticking again")
    tr = w.latest()
    assert (tr.x, tr.y, tr.theta) == pytest.approx((3.0, 1.5, 1.0))
    assert not control(client, router, "warp").ok
