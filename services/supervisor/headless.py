"""``brooks run``: the stack without a dashboard for N ticks; writes metrics.json and a trace.

It embeds its own router on a free port with a private namespace, supervises the services like
``brooks up``, resumes a lock-step run once everything is live, records ground truth, odometry and
arbiter status for ticks 0..N, pauses the simulator, fetches the final map, and writes
``OUT/metrics.json``, ``OUT/trace.csv`` (tick, robot, x, y, theta of ground truth) and the logs.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
import uuid
from dataclasses import replace
from pathlib import Path

from brooks import bus
from brooks.codec import DecodeError, decode
from brooks.logs import setup_logging
from brooks.messages import ArbiterStatus, MapSnapshot, Odom, Truth, WorldInfo
from brooks.procs import free_port
from services.supervisor.ready import resume_when_ready, sim_control, wait_ready
from services.supervisor.scenario import Scenario, ScenarioError, evaluate, load_scenario
from services.supervisor.supervisor import Supervisor
from services.supervisor.table import StackOptions, build_table, robot_ids

log = logging.getLogger("brooks.run")


class Recorder:
    """Collects Truth, Odom and ArbiterStatus for ticks 0..ticks of every robot.

    Truth is decoded as it comes (its tick says when the run is complete, ``done``); odometry
    and status are kept as raw bytes on Zenoh's thread and decoded after the run (``finish``),
    so recording takes little CPU from the control loop and never wakes the main thread.
    """

    def __init__(self, session, keys, robots: list[str], ticks: int):
        self.ticks = ticks
        self.robots = robots
        self.truth: dict[tuple[str, int], Truth] = {}
        self.odom: dict[tuple[str, int], Odom] = {}
        self.status: dict[tuple[str, int], ArbiterStatus] = {}
        self.done = threading.Event()
        self.first_tick: int | None = None
        self.received = 0  # Truth samples so far (progress, for the idle check)
        self.raw: list[tuple[type, bytes]] = []  # (expected type, payload), decoded in finish
        self._lock = threading.Lock()
        self.subs = []
        for r in robots:
            self.subs.append(session.declare_subscriber(keys.truth(r), self._on_truth))
            for key, cls in ((keys.odom(r), Odom), (keys.arbiter_status(r), ArbiterStatus)):
                self.subs.append(session.declare_subscriber(key, self._keeper(cls)))

    def _keeper(self, cls: type):
        return lambda sample: self.raw.append((cls, sample.payload.to_bytes()))

    def _on_truth(self, sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), Truth)
        except DecodeError as exc:
            log.warning("recorder: rejected a truth message: %s", exc)
            return
        with self._lock:
            self.received += 1
            if self.first_tick is None:
                self.first_tick = msg.tick
            last = self.first_tick + self.ticks
            if msg.tick <= last:
                self.truth[(msg.robot, msg.tick)] = msg
            if all((r, last) in self.truth for r in self.robots):
                self.done.set()

    def finish(self) -> None:
        """Decode the recorded odometry and status of ticks first..first+ticks."""
        base = self.first_tick or 0
        tables = {Odom: self.odom, ArbiterStatus: self.status}
        for cls, data in list(self.raw):
            try:
                msg = decode(data, cls)
            except DecodeError as exc:
                log.warning("recorder: rejected a message: %s", exc)
                continue
            if msg.tick - base <= self.ticks:
                tables[cls][(msg.robot, msg.tick)] = msg

    def close(self):
        for s in self.subs:
            s.undeclare()


def experiment(
    session, keys, table, scenario: Scenario, out: Path, sup: Supervisor, result: dict
) -> None:
    """The run itself, on its own thread while the supervisor loop runs."""
    opts = scenario.options
    robots = robot_ids(opts.robots)
    rec = Recorder(session, keys, robots, scenario.ticks)
    try:
        if opts.mode == "lockstep":
            if not resume_when_ready(session, keys, table, 120.0, sup.stop):
                result["error"] = "stack did not become ready (see logs)"
                return
        elif not wait_ready(session, keys, table, 120.0, sup.stop):
            result["error"] = "stack did not become ready (see logs)"
            return
        t0 = time.monotonic()
        idle_since = time.monotonic()
        seen = 0
        while not rec.done.wait(0.2) and not sup.stop.is_set():
            if rec.received != seen:
                seen, idle_since = rec.received, time.monotonic()
            elif time.monotonic() - idle_since > 60:
                result["error"] = f"no ground truth for 60 s after {seen} samples"
                return
        wall = time.monotonic() - t0
        sim_control(session, keys, "pause")
        rec.finish()
        world = bus.request(session, keys.world(), None, WorldInfo)
        dt = world[0].dt if world else 0.1
        from services.supervisor.metrics import run_metrics

        truth = sorted(rec.truth.values(), key=lambda t: (t.tick, t.robot))
        metrics = run_metrics(
            truth,
            list(rec.odom.values()),
            list(rec.status.values()),
            scenario.ticks,
            dt,
            wall,
            float(opts.params.get("follow", {}).get("setpoint", 0.5)),
        )
        metrics["seed"] = opts.seed
        metrics["mode"] = opts.mode
        metrics["map"] = opts.map
        if opts.mapper and world:
            last = (rec.first_tick or 0) + scenario.ticks
            metrics.update(map_metrics(session, keys, world[0], robots, out, last))
        if scenario.expect:
            metrics["checks"] = evaluate(metrics, scenario.expect)
        write_outputs(out, metrics, truth)
        result["metrics"] = metrics
    except Exception as exc:  # report, then let the supervisor shut everything down
        log.exception("run failed")
        result["error"] = str(exc)
    finally:
        rec.close()
        sup.stop.set()


def final_snapshot(session, keys, robot: str, last_tick: int, timeout: float = 60.0):
    """The mapper's snapshot once it has caught up with ``last_tick`` (it may lag the sim)."""
    deadline = time.monotonic() + timeout
    snap = None
    while time.monotonic() < deadline:
        snaps = bus.request(session, keys.map_snapshot(robot), None, MapSnapshot)
        snap = snaps[0] if snaps else snap
        if snap is not None and snap.tick >= last_tick:
            return snap
        time.sleep(0.2)
    log.warning(
        "mapper did not reach tick %d in %.0f s; using its map as it stands", last_tick, timeout
    )
    return snap


def map_metrics(
    session, keys, world: WorldInfo, robots: list[str], out: Path, last_tick: int
) -> dict:
    from services.mapper.metrics import map_metrics as compute

    snap = final_snapshot(session, keys, robots[0], last_tick)
    if snap is None:
        return {"map_points": 0}
    walls = [tuple(world.walls[i : i + 4]) for i in range(0, len(world.walls), 4)]
    try:
        from services.mapper.export import save_snapshot

        save_snapshot(snap, out / "map.map")
    except ImportError:
        pass
    return compute(snap.xy, snap.lines, walls)


def write_outputs(out: Path, metrics: dict, truth: list[Truth]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    with open(out / "trace.csv", "w") as f:
        f.write("tick,robot,x,y,theta\n")
        for t in truth:
            f.write(f"{t.tick},{t.robot},{t.x!r},{t.y!r},{t.theta!r}\n")


def main(scenario: Scenario, out: str | Path, stop: threading.Event | None = None) -> int:
    """Run ``scenario`` headless; 0 when it finished and every check held."""
    out = Path(out)
    port = free_port()
    namespace = f"run{uuid.uuid4().hex[:8]}"
    router = bus.open_session(bus.router_bus(port, namespace))
    client = bus.peer_bus(port, namespace)
    table = build_table(scenario.options)
    sup = Supervisor(client, table, out / "logs")
    if stop is not None:
        threading.Thread(target=lambda: (stop.wait(), sup.stop.set()), daemon=True).start()
    result: dict = {}
    try:
        with bus.open_session(client) as session:

            def ready(_sup):
                threading.Thread(
                    target=experiment,
                    daemon=True,
                    args=(session, client.keys, table, scenario, out, sup, result),
                ).start()

            sup.run(session, on_ready=ready)
    finally:
        router.close()
    if "error" in result:
        print(f"brooks run: {result['error']} (logs in {out / 'logs'})", file=sys.stderr)
        return 1
    metrics = result.get("metrics", {})
    print(json.dumps({k: v for k, v in metrics.items() if k != "checks"}, sort_keys=True))
    failed = [c for c in metrics.get("checks", []) if not c["ok"]]
    for c in metrics.get("checks", []):
        print(f"{'ok  ' if c['ok'] else 'FAIL'} {c['metric']} {c['want']} (got {c['actual']})")
    return 1 if failed else 0


def cli(argv: list[str]) -> int:
    from services.supervisor.up import add_stack_args, options_from_args

    parser = argparse.ArgumentParser(
        prog="brooks run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("scenario", nargs="?", help="scenario .toml (see docs/scenarios.md)")
    add_stack_args(parser)
    parser.add_argument("--ticks", type=int, default=None, help="ticks to run (default 600)")
    parser.add_argument("--out", default="runs/latest", help="output directory")
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(argv)
    base = Scenario(StackOptions(viewer=False, mode="lockstep"))
    if args.scenario:
        try:
            base = load_scenario(args.scenario)
        except ScenarioError as exc:
            parser.error(str(exc))
    opts = options_from_args(args, parser, base.options, viewer=False)
    ticks = args.ticks if args.ticks is not None else base.ticks
    if ticks < 1:
        parser.error(f"--ticks {ticks}: must be at least 1")
    setup_logging(args.log_level)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if opts.mode == "lockstep":  # end on exactly tick N, so the map is the same every run
        opts = replace(opts, pause_at=ticks)
    scenario = Scenario(opts, ticks, base.description, base.expect)
    return main(scenario, args.out, stop)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
