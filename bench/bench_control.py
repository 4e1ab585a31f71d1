"""Control-loop figures: lock-step ticks/s in one process and over Zenoh, and real-time latency.

    .venv/bin/python bench/bench_control.py [--ticks 3000] [--rt-ticks 1000] [--fast-ticks 600]

1. Lock-step ticks/s of avoid, follow and wander plus the resolver with the simulator (arena,
   seed 1): (a) ``brooks.launch.inprocess.run`` in this process; (b) ``brooks run --mode
   lockstep --no-mapper`` (real processes, embedded router on a free loopback port), ticks /
   ``wall_time_s`` from its metrics.json. Then a shorter lock-step run of the same services (own
   router here) to show where a tick's time goes: the timed sim (below), a probe process that
   stamps the arrival of sonar(k), every desire(k) and cmd(k), and each process's CPU per tick.
2. Real time: the same stack with the simulator in ``--mode realtime``, at speed 1 (the headline)
   and sped up (for comparison: on a loaded machine speed-up makes latency look better, since the
   processes never sleep long). The simulator process is the real sim service
   (``brooks.services.sim.service.cli``) with test-side wrappers, no service change: it stamps
   (CLOCK_MONOTONIC, shared by all processes) each Sonar just before it is published, each
   Command as it reaches the sim's Zenoh handler, and times ``Simulator.step``;
   latency(k) = cmd(k) arrival - sonar(k) publish. The probe measures the same one hop away
   (sonar(k) to cmd(k) arrival there; it misses the sonar's way out). Beside it, a raw Zenoh
   ping-pong over a router (two processes, ~300-byte msgpack payload, queue hand-off as in the
   services).

Targets: distributed lock-step >= 500 ticks/s (50x real time); control latency p99 < 5 ms.
The helper processes (probe, timed sim, ping, pong) are in ``control_roles.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import msgpack
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from control_roles import spawn_role, stop_proc  # noqa: E402

from brooks import bus  # noqa: E402
from brooks.procs import Child, free_port  # noqa: E402

BEHAVIOURS = ("avoid", "follow", "wander")
WARMUP = 20  # ticks dropped at the start of every series


# --- the stack ----------------------------------------------------------------------------------
class Stack:
    """An embedded router here plus sim, behaviours, arbiter and probe processes."""

    def __init__(self, workdir: Path, mode: str, speed: float = 1.0):
        self.dir = workdir
        workdir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.ns = f"bench{uuid.uuid4().hex[:6]}"
        self.router = bus.open_session(bus.router_bus(self.port, self.ns))
        self.client = bus.peer_bus(self.port, self.ns)  # as brooks run
        self.keys = self.client.keys
        self.procs: list = []
        self.tick = 0  # newest clock tick seen (the callback only stores an int)
        self.clock = self.router.declare_subscriber(self.keys.clock(), self._on_clock)
        bus_args = self.client.to_args()
        self.probe_out = workdir / f"probe-{self.ns}.json"
        self.sim_out = workdir / f"sim-{self.ns}.json"
        self.probe = spawn_role("probe", [str(self.probe_out), *bus_args], workdir / "probe.log")
        try:
            self._start(mode, speed, bus_args)
        except BaseException:
            self.close()
            raise

    def _start(self, mode: str, speed: float, bus_args: list[str]) -> None:
        workdir = self.dir
        self.probe.stdout.readline()
        sim = ["--map", "arena", "--seed", "1", "--mode", mode, "--speed", repr(speed), *bus_args]
        self.procs.append(spawn_role("timed-sim", [str(self.sim_out), "--", *sim], workdir / "sim"))
        for i, name in enumerate(BEHAVIOURS):
            args = ["behaviour", name, "--seed", str(1000 + i), *bus_args]
            self.procs.append(Child(name, args, workdir / f"{name}.log"))
        self.procs.append(Child("arbiter", ["arbiter", *bus_args], workdir / "arbiter.log"))

    def _on_clock(self, sample) -> None:
        self.tick = msgpack.unpackb(sample.payload.to_bytes())["tick"]

    def wait_ready(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            b = bus.alive_names(self.router, self.keys.alive_behaviours("r0"), 0.5)
            c = bus.alive_names(self.router, self.keys.alive_controllers("r0"), 0.5)
            s = bus.alive_names(self.router, self.keys.alive_all(), 0.5)
            if set(BEHAVIOURS) <= b and "arbiter" in c and "sim" in s:
                return
            time.sleep(0.2)
        raise RuntimeError(f"stack not ready after {timeout:.0f} s (logs in {self.dir})")

    def control(self, op: str) -> None:
        from brooks.messages import Reply, SimControl

        replies = bus.request(self.router, self.keys.sim_control(), SimControl(op=op), Reply)
        if not replies or not replies[0].ok:
            raise RuntimeError(f"sim did not accept {op}: {replies}")

    def cpu(self) -> dict[str, float]:
        """CPU seconds (user + system) used so far by each service and by this process."""
        tick = os.sysconf("SC_CLK_TCK")
        out = {}
        for p in self.procs:
            fields = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
            out[getattr(p, "name", "sim")] = (int(fields[11]) + int(fields[12])) / tick
        t = os.times()
        out["router+bench"] = t.user + t.system  # the probe is not counted
        return out

    def close(self) -> tuple[list, dict]:
        """Stop everything; return the probe's rows and the timed sim's stamps (or {})."""
        for p in reversed(self.procs):
            p.stop() if isinstance(p, Child) else stop_proc(p)
        stop_proc(self.probe)
        self.clock.undeclare()
        self.router.close()
        rows = json.loads(self.probe_out.read_text()) if self.probe_out.exists() else []
        stamps = json.loads(self.sim_out.read_text()) if self.sim_out.exists() else {}
        return rows, stamps


def by_tick(rows: list, kind: str, last: bool = False) -> dict[int, int]:
    """tick -> first (or last) arrival time in ns of ``kind`` ("desire": any behaviour)."""
    out: dict[int, int] = {}
    for ns, name, tick in rows:
        k = "desire" if name in BEHAVIOURS else name
        if k == kind and (last or tick not in out):
            out[tick] = ns
    return out


def pct(values_ns, q) -> float:
    """Percentile ``q`` of ``values_ns`` in ms."""
    return float(np.percentile(np.asarray(values_ns) / 1e6, q))


def summary(values_ns) -> str:
    return (
        f"p50 {pct(values_ns, 50):.2f} ms, p99 {pct(values_ns, 99):.2f} ms, "
        f"max {pct(values_ns, 100):.1f} ms (n {len(values_ns)})"
    )


# --- the measurements --------------------------------------------------------------------------
def bench_inprocess(ticks: int) -> float:
    from brooks.launch.inprocess import run

    s = run("arena", ticks, 1)
    print(
        f"1a in-process lock-step: {s.ticks} ticks in {s.wall_s:.2f} s: {s.ticks_per_s:.0f} ticks/s"
    )
    return s.ticks_per_s


def bench_brooks_run(ticks: int, workdir: Path) -> float:
    out = workdir / "run"
    cmd = [sys.executable, "-m", "brooks", "run", "--map", "arena", "--ticks", str(ticks)]
    cmd += ["--seed", "1", "--mode", "lockstep", "--no-mapper", "--out", str(out)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    m = json.loads((out / "metrics.json").read_text())
    rate = m["ticks"] / m["wall_time_s"]
    print(
        f"1b distributed lock-step (brooks run): {m['ticks']} ticks in {m['wall_time_s']:.2f} s: "
        f"{rate:.0f} ticks/s"
    )
    return rate


def bench_breakdown(ticks: int, workdir: Path) -> float:
    """Lock-step with the timed sim and the probe: ticks/s, CPU per tick, the split of a tick."""
    stack = Stack(workdir / "lockstep", "lockstep")
    try:
        stack.wait_ready()
        cpu0, tick0 = stack.cpu(), stack.tick
        stack.control("resume")
        deadline = time.monotonic() + 60 + ticks / 50
        while time.monotonic() < deadline and stack.tick <= ticks + WARMUP + 1:
            time.sleep(0.2)
        cpu1, tick1 = stack.cpu(), stack.tick
    finally:
        rows, stamps = stack.close()
    n = max(tick1 - tick0, 1)
    per_tick = {k: (cpu1[k] - cpu0[k]) / n * 1e3 for k in cpu0}
    sent, got, steps = (int_keys(stamps.get(k, {})) for k in ("sent", "got", "steps"))
    sonar, desire, cmd = by_tick(rows, "sonar"), by_tick(rows, "desire", True), by_tick(rows, "cmd")
    ks = [k for k in sorted(sonar) if WARMUP <= k < tick1 - 2]
    ks = [k for k in ks if k + 1 in sonar and k in desire and k in cmd and k in got and k in steps]
    rate = (len(ks) - 1) / ((sonar[ks[-1]] - sonar[ks[0]]) / 1e9)
    seg = {
        "sonar(k) publish -> cmd(k) at the sim (behaviours, arbiter, 3 hops)": [
            got[k] - sent[k] for k in ks
        ],
        "  probe: sonar(k) -> last desire(k) (behaviours + 1 hop)": [
            desire[k] - sonar[k] for k in ks
        ],
        "  probe: last desire(k) -> cmd(k) (arbiter + 1 hop)": [cmd[k] - desire[k] for k in ks],
        "cmd(k) at the sim -> sonar(k+1) publish (sim)": [sent[k + 1] - got[k] for k in ks],
        "  of which Simulator.step": [steps[k] for k in ks],
    }
    print(f"   timed lock-step stack: {len(ks)} ticks at {rate:.0f} ticks/s; split of a tick:")
    for name, v in seg.items():
        print(f"     {name}: p50 {pct(v, 50):.2f} ms, p90 {pct(v, 90):.2f} ms")
    print(
        f"   CPU ms per tick: total {sum(per_tick.values()):.2f}: "
        + ", ".join(f"{k} {v:.2f}" for k, v in per_tick.items())
    )
    return rate


def int_keys(d: dict) -> dict[int, int]:
    return {int(k): v for k, v in d.items()}


def bench_realtime(ticks: int, speed: float, workdir: Path) -> dict:
    """Real-time stack at ``speed``: latency sonar publish -> cmd at the sim, and at the probe."""
    stack = Stack(workdir / f"rt{speed:g}", "realtime", speed)
    try:
        stack.wait_ready()
        time.sleep((ticks + 2 * WARMUP) * 0.1 / speed)
        end = stack.tick  # the arbiter stops first: ticks after this go unanswered
    finally:
        rows, stamps = stack.close()
    sent, got = int_keys(stamps.get("sent", {})), int_keys(stamps.get("got", {}))
    first = min(got) + WARMUP if got else 0
    ticks_seen = [k for k in sent if first <= k <= end - 2]
    sim_lat = [got[k] - sent[k] for k in ticks_seen if k in got]
    p_sonar, p_cmd = by_tick(rows, "sonar"), by_tick(rows, "cmd")
    probe_lat = [p_cmd[k] - p_sonar[k] for k in ticks_seen if k in p_sonar and k in p_cmd]
    missing = len(ticks_seen) - len(sim_lat)
    print(
        f"2  real time, speed {speed:g} (period {100 / speed:.0f} ms), {len(ticks_seen)} ticks, "
        f"{missing} without a command:"
    )
    print(f"     sonar publish -> cmd at the sim: {summary(sim_lat)}")
    print(f"     sonar -> cmd at the probe:       {summary(probe_lat)}")
    over = sum(1 for v in sim_lat if v > 5e6)
    print(f"     ticks over 5 ms at the sim: {over} ({100 * over / max(len(sim_lat), 1):.1f} %)")
    return {"p50": pct(sim_lat, 50), "p99": pct(sim_lat, 99)}


def bench_pingpong(n: int, workdir: Path) -> None:
    port, ns = free_port(), f"bench{uuid.uuid4().hex[:6]}"
    router = bus.open_session(bus.router_bus(port, ns))
    args = bus.client_bus(port, ns).to_args()
    pong = spawn_role("pong", args, workdir / "pong.log")
    try:
        pong.stdout.readline()
        ping = spawn_role("ping", [str(n), *args], workdir / "ping.log")
        out, _ = ping.communicate(timeout=120)
        rtts = json.loads(out.strip().splitlines()[-1])
    finally:
        stop_proc(pong)
        router.close()
    print(f"2  raw Zenoh ping-pong via the router (~300-byte msgpack): round trip {summary(rtts)}")


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--ticks", type=int, default=3000, help="lock-step ticks (in-process, brooks run)"
    )
    p.add_argument("--probe-ticks", type=int, default=1000, help="lock-step ticks under the probe")
    p.add_argument("--rt-ticks", type=int, default=1000, help="real-time ticks at speed 1")
    p.add_argument("--fast-ticks", type=int, default=600, help="real-time ticks at --speed")
    p.add_argument("--speed", type=float, default=5.0, help="real-time factor of the fast run")
    p.add_argument("--pings", type=int, default=2000)
    a = p.parse_args(argv)
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores")
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_control.") as tmp:
        work = Path(tmp)
        inproc = bench_inprocess(a.ticks)
        dist = bench_brooks_run(a.ticks, work)
        print(
            f"   ratio in-process / distributed: {inproc / dist:.1f}x; distributed is "
            f"{dist * 0.1:.0f}x real time (target 500 ticks/s, 50x)"
        )
        bench_breakdown(a.probe_ticks, work)
        rt = bench_realtime(a.rt_ticks, 1.0, work)
        if a.fast_ticks:
            bench_realtime(a.fast_ticks, a.speed, work)
        bench_pingpong(a.pings, work)
        print(f"   control latency at speed 1: p99 {rt['p99']:.2f} ms (target < 5 ms)")
    load = os.getloadavg()
    print(f"done in {time.monotonic() - t0:.0f} s; load average now {load[0]:.1f} {load[1]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
