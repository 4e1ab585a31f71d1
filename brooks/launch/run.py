"""``brooks run``: the stack without a dashboard for N ticks; writes metrics.json and a trace.

It embeds its own router on a free port with a private namespace, supervises the services like
``brooks up``, resumes a lock-step run once everything is live, records ground truth, odometry and
arbiter status for run steps 0..N (recorder.py), fires the scenario's events (events.py), pauses
the simulator, fetches the final map, and writes ``OUT/metrics.json``, ``OUT/trace.csv`` (per tick
and robot: true and odometry pose, the winner, each behaviour's state, the command), ``OUT/run.png``
(brooks/runplot.py) and the logs, and prints a short summary. The run is honest: a restart, a
stalled or silent service, a tick with no command, a missing required behaviour or a late one that
the scenario did not ask for fails it (exit 1) with one line each: the service, what happened, the
first tick.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
import uuid
from dataclasses import replace
from pathlib import Path

from brooks import bus, node
from brooks.behaviour import parse_value
from brooks.edges import SET_POINT
from brooks.launch.events import SETTLE_TICKS, EventDriver, Fired, excuses
from brooks.launch.metrics import (
    late_rows,
    run_metrics,
    settle_faults,
    status_faults,
    summary_lines,
)
from brooks.launch.ready import resume_when_ready, sim_control, wait_ready
from brooks.launch.recorder import Recorder, trace_rows, write_trace
from brooks.launch.scenario import (
    Scenario,
    ScenarioError,
    check_event_ticks,
    evaluate,
    load_scenario,
)
from brooks.launch.seedmetrics import seed_metrics
from brooks.launch.supervisor import Supervisor
from brooks.launch.table import StackOptions, build_table, robot_ids
from brooks.launch.tablewatch import TableWatch
from brooks.launch.up import add_stack_args, options_from_args, record_path
from brooks.mapfile import MapData, from_flat, save_map
from brooks.mapmetrics import map_metrics
from brooks.messages import MapSnapshot, WorldInfo
from brooks.procs import free_port
from brooks.runplot import draw_run

log = logging.getLogger("brooks.run")
MAX_FAULT_LINES = 20


IDLE_S = 60.0
"""s without ground truth after which a run gives up (the machine may be slow, not the stack)."""
IDLE_AFTER_FAULT_S = 10.0
"""The same once a fault has been seen (a stalled simulator would otherwise cost a minute)."""


class Progress:
    """The idle check: False once no ground truth arrived for too long, or a stop was asked."""

    def __init__(self, rec: Recorder, sup: Supervisor, result: dict):
        self.rec, self.sup, self.result = rec, sup, result
        self.watch: TableWatch | None = None
        self.driver: EventDriver | None = None
        self.seen, self.since = -1, time.monotonic()

    def __call__(self) -> bool:
        if self.sup.stop.is_set():
            self.result.setdefault("error", "stopped before the run's end")
            return False
        now = time.monotonic()
        if self.rec.received != self.seen or (self.driver and self.driver.busy):
            self.seen, self.since = self.rec.received, now
            return True
        limit = IDLE_AFTER_FAULT_S if self.watch and self.watch.faults else IDLE_S
        if now - self.since > limit:
            self.result["error"] = (
                f"no ground truth for {limit:.0f} s after run step {self.rec.step}; "
                f"the run ended early"
            )
            return False
        return True


def experiment(
    session, keys, table, scenario: Scenario, out: Path, sup: Supervisor, result: dict
) -> None:
    """The run itself, on its own thread while the supervisor loop runs."""
    opts = scenario.options
    robots = robot_ids(opts.robots)
    rec = Recorder(session, keys, robots, scenario.ticks)
    progress = Progress(rec, sup, result)
    watch = driver = None
    try:
        if opts.mode == "lockstep":
            rec.arm()  # the simulator publishes nothing before it is resumed
            if not resume_when_ready(session, keys, table, 120.0, sup.stop):
                result["error"] = "stack did not become ready (see logs)"
                return
        elif wait_ready(session, keys, table, 120.0, sup.stop):
            rec.arm()  # real time: from the first tick after the stack is ready
        else:
            result["error"] = "stack did not become ready (see logs)"
            return
        t0 = time.monotonic()
        watch = progress.watch = TableWatch(sup, rec).start()
        lockstep = opts.mode == "lockstep"
        driver = progress.driver = EventDriver(session, keys, sup, rec, watch, lockstep, sup.stop)
        driver.run(scenario.events, progress)
        while not rec.done.wait(0.2) and progress():
            pass
        wall = time.monotonic() - t0
        sim_control(session, keys, "pause")
        world = bus.request(session, keys.world(), None, WorldInfo)
        dt = world[0].dt if world else 0.1
        missing = rec.settle()  # the last ticks' status leaves the arbiter after their truth
        watch.stop()
        watch.poll()
        if not rec.truth:
            return
        rec.finish()
        report(result, scenario, rec, watch, driver, wall, dt, missing)
        metrics = result["metrics"]
        data = None
        if opts.mapper and world and rec.segments:
            seg = rec.segments[-1]
            last = seg.first + min(rec.step, scenario.ticks) - seg.base
            scored, data = score_final_map(session, keys, world[0], robots, out, last, seg.epoch)
            metrics.update(scored)
        if scenario.expect:
            metrics["checks"] = evaluate(metrics, scenario.expect)
        write_outputs(out, metrics, rec)
        walls = world[0].walls if world else []
        title = scenario.description or f"{opts.map}, seed {opts.seed}"
        draw_run(
            out / "run.png", walls, trace_rows(rec)[1], data, f"{title} ({scenario.ticks} ticks)"
        )
    except Exception as exc:  # report, then let the supervisor shut everything down
        log.exception("run failed")
        result["error"] = str(exc)
    finally:
        if watch is not None:
            watch.stop()
        if driver is not None:
            driver.release()
        rec.close()
        sup.stop.set()


def report(
    result: dict, scenario: Scenario, rec, watch, driver, wall: float, dt: float, missing=()
) -> None:
    """The metrics, and every fault and failed event as one line each, into ``result``;
    ``missing``: the (robot, step) whose status never came (``Recorder.settle``)."""
    opts, ticks = scenario.options, scenario.ticks
    status = list(rec.status.values())
    truth = sorted(rec.truth.values(), key=lambda t: (t.tick, t.robot))
    set_point = follow_set_point(opts)
    m = run_metrics(truth, list(rec.odom.values()), status, ticks, dt, wall, set_point, rec.robots)
    m.update(seed_metrics(truth, list(rec.odom.values()), status, opts, scenario.centre, set_point))
    m["seed"], m["mode"], m["map"] = opts.seed, opts.mode, opts.map
    m["ticks_recorded"] = len({t.tick for t in truth})
    m["resets_seen"] = max(len(rec.segments) - 1, 0)
    m["service_restarts"] = watch.restarts_seen()
    faults = watch.lines() + status_faults(status, rec.robots, ticks, excuses(driver.fired, ticks))
    faults += settle_faults(list(missing), min(rec.step, ticks), rec.settle_s)
    m["faults"] = [{"tick": k, "service": s, "what": w} for k, s, w in sorted(faults)]
    m["events"] = [dict(f.row(), **window_counts(rec, f)) for f in driver.fired]
    lines = [f"fault at tick {k}: {s} {w}" for k, s, w in sorted(faults)]
    for f in driver.fired:
        if not f.ok:
            lines.append(f"event at tick {f.event.tick} ({f.event.label()}) failed: {f.message}")
    result["metrics"], result["faults"] = m, lines


def follow_set_point(opts: StackOptions) -> float:
    """The set point the follow error is scored against, m: the scenario's ``[params.follow]
    setpoint``, else ``brooks.edges.SET_POINT`` (follow's default)."""
    given = opts.params.get("follow", {}).get("setpoint")
    return SET_POINT if given is None else float(parse_value(given))


def window_counts(rec: Recorder, f: Fired) -> dict:
    """Robot-ticks in an event's window ``[tick, done + SETTLE_TICKS]`` with no command, and
    with a live behaviour late: what the event actually cost (it is excused, not hidden)."""
    if f.fired < 0:
        return {"uncommanded": None, "late": None}
    last = min(f.done + SETTLE_TICKS, rec.ticks)
    steps = [(r, k) for r in rec.robots for k in range(f.event.tick, last + 1)]
    return {
        "uncommanded": sum(1 for key in steps if key not in rec.status),
        "late": sum(1 for key in steps if key in rec.status and late_rows(rec.status[key])),
    }


def final_snapshot(
    session, keys, robot: str, last_tick: int, epoch: int = 0, timeout: float = 60.0
):
    """The mapper's snapshot once it has caught up with ``last_tick`` of ``epoch`` (it may lag
    the sim; a snapshot of epoch 0 is a mapper that does not stamp epochs)."""
    deadline = time.monotonic() + timeout
    snap = None
    while time.monotonic() < deadline:
        snaps = bus.request(session, keys.map_snapshot(robot), None, MapSnapshot)
        snap = snaps[0] if snaps else snap
        if snap is not None and snap.tick >= last_tick and snap.epoch in (0, epoch):
            return snap
        time.sleep(0.2)
    log.warning(
        "mapper did not reach tick %d in %.0f s; using its map as it stands", last_tick, timeout
    )
    return snap


def score_final_map(
    session, keys, world: WorldInfo, robots: list[str], out: Path, last_tick: int, epoch: int = 0
) -> tuple[dict, MapData | None]:
    """Fetch the first robot's final map from its mapper, write it to ``OUT/map.map`` and score
    it against the world's true walls (``brooks.mapmetrics.map_metrics``); (scores, the map)."""
    snap = final_snapshot(session, keys, robots[0], last_tick, epoch)
    if snap is None:
        return {"map_points": 0}, None
    walls = [tuple(world.walls[i : i + 4]) for i in range(0, len(world.walls), 4)]
    data = from_flat(snap.xy, snap.lines)
    save_map(data, out / "map.map")
    return map_metrics(snap.xy, snap.lines, walls), data


def write_outputs(out: Path, metrics: dict, rec: Recorder) -> None:
    """``OUT/metrics.json`` and ``OUT/trace.csv`` (``recorder.trace_rows``, full precision)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    write_trace(out / "trace.csv", *trace_rows(rec))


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
    metrics = result.get("metrics", {})
    if metrics:
        quiet = ("checks", "events", "faults")
        print(json.dumps({k: v for k, v in metrics.items() if k not in quiet}, sort_keys=True))
        print("\n".join(summary_lines(metrics)))
    failed = [c for c in metrics.get("checks", []) if not c["ok"]]
    for c in metrics.get("checks", []):
        print(f"{'ok  ' if c['ok'] else 'FAIL'} {c['metric']} {c['want']} (got {c['actual']})")
    faults = result.get("faults", [])
    for line in faults[:MAX_FAULT_LINES]:
        print(f"brooks run: {line}", file=sys.stderr)
    if len(faults) > MAX_FAULT_LINES:
        print(
            f"brooks run: ... {len(faults) - MAX_FAULT_LINES} more in metrics.json", file=sys.stderr
        )
    if "error" in result:
        print(f"brooks run: {result['error']} (logs in {out / 'logs'})", file=sys.stderr)
    return 1 if failed or faults or "error" in result else 0


def cli(argv: list[str]) -> int:
    """``brooks run``: the scenario and flags checked (exit 2 on a bad one), then the run."""
    parser = argparse.ArgumentParser(
        prog="brooks run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("scenario", nargs="?", help="scenario .toml (see docs/scenarios.md)")
    add_stack_args(parser)
    parser.add_argument(
        "--ticks", type=node.positive(int), default=None, help="ticks to run (default 600)"
    )
    parser.add_argument("--out", default="runs/latest", help="output directory")
    parser.add_argument("--log-level", default="WARNING", help="DEBUG, INFO, WARNING or ERROR")
    args = parser.parse_args(argv)
    base = Scenario(StackOptions(viewer=False, mode="lockstep"))
    if args.scenario:
        try:
            base = load_scenario(args.scenario)
        except ScenarioError as exc:
            parser.error(str(exc))
    record = record_path(args.record, args.out, parser)  # --record: OUT/recording.mcap
    opts = options_from_args(args, parser, base.options, viewer=False, record=record)
    ticks = args.ticks if args.ticks is not None else base.ticks
    if ticks < 1:
        parser.error(f"--ticks {ticks}: must be at least 1")
    try:
        check_event_ticks(base.events, ticks, "events")
    except ScenarioError as exc:
        parser.error(str(exc))
    renumbered = any(
        e.op == "reset" or (e.name == "sim" and e.op == "restart") for e in base.events
    )
    if opts.mode == "lockstep" and not renumbered:
        opts = replace(opts, pause_at=ticks)  # end on exactly tick N: the same map every run
    scenario = Scenario(opts, ticks, base.description, base.expect, base.events, base.centre)
    return node.run(args, main, scenario, args.out)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
