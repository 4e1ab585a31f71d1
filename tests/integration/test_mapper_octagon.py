"""The mapper over the real router: lock-step sim on the octagon + mapper + a test controller
that drives one lap round the octagon; checks points, lines, the snapshot, and that the exported
map loads and drives a new simulator. Once with the cone sonar (the simulator's default) and the
mapper's grid, once with MobileSim's ray sonar and ``--no-grid``.

Thresholds come from measured runs (docs/mapper.md, "Integration figures").
"""

from __future__ import annotations

import math
import threading

import pytest

from brooks import bus
from brooks.mapfile import from_flat, load_map, save_map
from brooks.mapmetrics import map_metrics
from brooks.messages import (
    Command,
    MapLines,
    MapPoints,
    MapSnapshot,
    Odom,
    Pose,
    Reply,
    RobotInfo,
    SimControl,
    Truth,
    WorldInfo,
)
from tests.conftest import wait_for

CENTRE, RADIUS, SPEED = (6.0, 6.0), 2.65, 0.4  # m, m, m/s: a lap round the octagon
LAP_TICKS = 440  # 16.7 m at 0.4 m/s is 416 ticks of 0.1 s, plus the ramp


class Driver:
    """Acts as r0's controller: answers every tick's Truth (published after odom and sonar) with
    a command that circles the octagon, closed loop on Truth (a test may use it), and records
    the mapper's output."""

    def __init__(self, session, keys, ticks: int):
        self.keys, self.ticks = keys, ticks
        self.lock = threading.Lock()
        self.inbox = bus.Inbox(Truth, name="driver")
        self.maps = bus.Inbox((Pose, MapPoints, MapLines), name="maps")
        self.truth: dict[int, Truth] = {}
        self.pose: dict[int, Pose] = {}
        self.points: list[MapPoints] = []
        self.lines: list[MapLines] = []
        self.subs = [
            session.declare_subscriber(keys.truth("r0"), self.inbox),
            session.declare_subscriber(keys.map_pose("r0"), self.maps),
            session.declare_subscriber(keys.map_points("r0"), self.maps),
            session.declare_subscriber(keys.map_lines("r0"), self.maps),
        ]
        self.pub = bus.publisher(session, keys.cmd("r0"))
        self.token = session.liveliness().declare_token(keys.alive_controller("r0", "test"))
        self.done = threading.Event()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _command(self, tr: Truth) -> Command:
        dx, dy = tr.x - CENTRE[0], tr.y - CENTRE[1]
        tangent = math.atan2(dy, dx) + math.pi / 2 - 0.8 * (RADIUS - math.hypot(dx, dy))
        err = (tangent - tr.theta + math.pi) % (2 * math.pi) - math.pi
        w = max(-1.0, min(1.0, SPEED / RADIUS + 2.0 * err))
        return Command("r0", tr.tick, tr.t, SPEED, rot_vel=w, source="test", epoch=tr.epoch)

    def _run(self):
        while not self.stop.is_set():
            item = self.inbox.get(timeout=0.1)
            if item is None:
                continue
            tr = item[1]
            self.truth[tr.tick] = tr
            if tr.tick >= self.ticks:
                self.done.set()
                stop = Command("r0", tr.tick, tr.t, 0.0, source="test", epoch=tr.epoch)
                bus.put(self.pub, stop)
            else:
                bus.put(self.pub, self._command(tr))

    def pump(self):
        for _key, msg in self.maps.drain():
            if isinstance(msg, Pose):
                self.pose[msg.tick] = msg
            elif isinstance(msg, MapPoints):
                self.points.append(msg)
            else:
                self.lines.append(msg)

    def close(self):
        self.stop.set()
        self.thread.join(2)
        self.token.undeclare()


def snapshot(client, keys) -> MapSnapshot:
    snaps = bus.request(client, keys.map_snapshot("r0"), None, MapSnapshot)
    assert len(snaps) == 1
    return snaps[0]


# measured (seed 1, one lap; docs/mapper.md): ray sonar with --no-grid: 2035 points, median
# 0.014 m, p95 0.035 m, coverage 0.83, false 0.0; cone sonar with the grid (the default): 1673
# points, median 0.021 m, p95 0.064 m, coverage 0.61, false 0.0.
# Thresholds leave room for other seeds and sim changes but not for the cone sonar's points on
# the transducer axis (median 0.158 m, coverage 0.41, false 0.89 over the same lap).
LIMITS = {
    # sonar: (mapper flags, min points, max median m, max p95 m, min coverage, max false)
    "ray": (("--no-grid",), 1500, 0.03, 0.1, 0.7, 0.1),
    "cone": ((), 1200, 0.04, 0.15, 0.5, 0.15),
}


@pytest.mark.timeout(240)
@pytest.mark.parametrize("sonar", ["cone", "ray"])
def test_mapper_maps_the_octagon(services, router, client, tmp_path, sonar):
    flags, min_points, max_median, max_p95, min_coverage, max_false = LIMITS[sonar]
    keys = router.keys
    services.start(
        "sim", "sim", "--mode", "lockstep", "--map", "octagon", "--seed", "1", "--sonar", sonar
    )
    mapper = services.start("mapper", "mapper", "--robot", "r0", *flags)
    wait_for(
        lambda: {"sim", "mapper.r0"} <= bus.alive_names(client, keys.alive_all()),
        timeout=30,
        what="sim and mapper tokens",
    )
    driver = Driver(client, keys, LAP_TICKS)
    try:
        wait_for(
            lambda: "test" in bus.alive_names(client, keys.alive_controllers("r0")),
            timeout=10,
            what="the test's controller token",
        )
        [reply] = bus.request(client, keys.sim_control(), SimControl(op="resume"), Reply)
        assert reply.ok
        wait_for(driver.done.is_set, timeout=150, what=f"{LAP_TICKS} ticks")
        [world] = bus.request(client, keys.world(), None, WorldInfo)
        [info] = bus.request(client, keys.robot_info("r0"), None, RobotInfo)
        wait_for(
            lambda: (driver.pump(), max(driver.pose, default=-1) >= LAP_TICKS)[1],
            timeout=30,
            what="the mapper to catch up",
        )
        snap = snapshot(client, keys)
    finally:
        driver.close()

    # one pose per tick, batches numbered without gaps, every batch point in the snapshot
    assert set(range(LAP_TICKS)) <= set(driver.pose)
    seqs = [b.seq for b in driver.points]
    assert seqs == list(range(len(seqs)))
    assert snap.seq >= seqs[-1]
    published = sum(len(b.xy) for b in driver.points)
    assert published <= len(snap.xy)
    sizes = [len(b.xy) // 2 for b in driver.points]
    assert max(sizes) == 5 and sizes.count(5) >= 0.95 * len(sizes)  # batches of five, mostly
    assert driver.lines and driver.lines[-1].lines

    # dead reckoning: the loop closes within the odometry error (no truth used by the mapper)
    end = driver.truth[LAP_TICKS - 1]
    pose = driver.pose[LAP_TICKS - 1]
    drift = math.hypot(pose.x - end.x, pose.y - end.y)
    print(f"dead reckoning drift after one lap: {drift:.3f} m")
    assert drift < 0.1  # measured 0.002 m

    walls = [world.walls[i : i + 4] for i in range(0, len(world.walls), 4)]
    m = map_metrics(snap.xy, snap.lines, walls)
    print("map metrics:", m)
    assert m["map_points"] > min_points
    assert m["map_point_err_median_m"] < max_median
    assert m["map_point_err_p95_m"] < max_p95
    assert m["map_line_coverage"] > min_coverage
    assert m["map_line_false_frac"] < max_false

    # export, load back, and drive a fresh simulator on the learned map
    path = tmp_path / "learned.map"
    save_map(from_flat(snap.xy, snap.lines, (info.start_x, info.start_y, info.start_theta)), path)
    learned = load_map(path)
    assert len(learned.lines) == len(snap.lines) // 4
    assert learned.start_pose() == pytest.approx((6.0, 3.35, 0.0), abs=1e-3)
    for child in services.children:
        child.stop()
    assert mapper.proc.returncode == 0  # SIGTERM: clean exit
    services.start("sim2", "sim", "--mode", "lockstep", "--map", str(path), "--seed", "2")
    got = {}

    def world2():
        replies = bus.request(client, keys.world(), None, WorldInfo, timeout=1.0)
        if replies:
            got["w"] = replies[0]
        return bool(replies)

    wait_for(world2, timeout=30, what="the second simulator")
    assert len(got["w"].walls) == len(snap.lines)
    odoms = bus.Inbox(Odom, name="odom2")
    sub = client.declare_subscriber(keys.odom("r0"), odoms)
    [reply] = bus.request(client, keys.sim_control(), SimControl(op="resume"), Reply)
    assert reply.ok
    first = wait_for(lambda: odoms.get(0.1), timeout=20, what="odometry from the second sim")
    sub.undeclare()
    assert (first[1].x, first[1].y) == pytest.approx((6.0, 3.35), abs=0.01)
