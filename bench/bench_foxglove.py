"""What the Foxglove bridge costs and writes: a lock-step run with and without ``brooks foxglove``.

    .venv/bin/python bench/bench_foxglove.py [--ticks 1000] [--rounds 2]

Each round runs the same stack twice over a router in this process (free loopback port, its own
namespace): the simulator (lock-step, the arena, seed 1, paused at tick ``--ticks``), the mapper,
avoid, follow and wander (seed 1) and the arbiter; the second time also ``brooks foxglove
--no-server --mcap FILE``. It times resume -> the arbiter's status of the last tick (ticks/s),
reads the bridge's CPU time from /proc, stops it (SIGTERM) and reads the MCAP back with the
``mcap`` reader: bytes, bytes per tick, messages per topic. The bridge is not a controller, so the
simulator never waits for it: the ratio is what its CPU takes from the stack on this machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks import bus  # noqa: E402
from brooks.messages import ArbiterStatus, Reply, SimControl  # noqa: E402
from brooks.procs import Child, free_port  # noqa: E402

BEHAVIOURS = ("avoid", "follow", "wander")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise SystemExit(f"timed out waiting for {what}")


def run_once(ticks: int, workdir: Path, bridge: bool) -> dict:
    """One lock-step run of ``ticks`` ticks; its rate and, with the bridge, the file's figures."""
    port, ns = free_port(), f"b{uuid.uuid4().hex[:8]}"
    router = bus.open_session(bus.router_bus(port, ns))
    cfg = bus.client_bus(port, ns)
    keys = cfg.keys
    args = cfg.to_args()
    env = {"BROOKS_CREDENTIALS": str(workdir / "no-credentials")}  # an open router
    procs, last, done = [], [-1], threading.Event()

    def on_status(_key, msg):
        last[0] = max(last[0], msg.tick)
        if msg.tick >= ticks:
            done.set()

    try:
        session = bus.open_session(cfg)
        sub = session.declare_subscriber(
            keys.arbiter_status("r0"), bus.Inbox(ArbiterStatus, on_message=on_status)
        )
        mcap = workdir / f"run-{ns}.mcap"

        def start(name, *argv):
            procs.append(Child(name, [*argv, *args], workdir / f"{ns}-{name}.log", env=env))
            return procs[-1]

        start("sim", "sim", "--mode", "lockstep", "--map", "arena", "--seed", "1",
              "--pause-at", str(ticks))  # fmt: skip
        start("mapper", "mapper")
        for b in BEHAVIOURS:
            start(b, "behaviour", b, "--seed", "1")
        start("arbiter", "arbiter")
        fox = start("foxglove", "foxglove", "--no-server", "--mcap", str(mcap)) if bridge else None
        wait(lambda: bus.alive_names(session, keys.alive_behaviours("r0")) >= set(BEHAVIOURS),
             60, "behaviours")  # fmt: skip
        wait(lambda: "arbiter" in bus.alive_names(session, keys.alive_controllers("r0")),
             60, "arbiter")  # fmt: skip
        if fox is not None:
            wait(lambda: "snapshot of" in fox.log_text(), 60, "the bridge")
        time.sleep(0.5)
        cpu0 = cpu_s(fox.pid) if fox else 0.0
        t0 = time.monotonic()
        [reply] = bus.request(session, keys.sim_control(), SimControl(op="resume"), Reply)
        assert reply.ok, reply
        if not done.wait(600):
            raise SystemExit(f"the run stopped at tick {last[0]}")
        wall = time.monotonic() - t0
        out = {"ticks_per_s": ticks / wall}
        if fox is not None:
            time.sleep(0.5)
            out["bridge_cpu_ms_per_tick"] = 1000 * (cpu_s(fox.pid) - cpu0) / ticks
            t1 = time.monotonic()
            assert fox.stop() == 0, fox.log_text()[-2000:]
            out["stop_s"] = time.monotonic() - t1
            with open(mcap, "rb") as f:
                s = make_reader(f).get_summary()
            counts = s.statistics.channel_message_counts
            out["bytes"] = mcap.stat().st_size
            out["bytes_per_tick"] = out["bytes"] / (ticks + 1)
            out["topics"] = {ch.topic: counts.get(cid, 0) for cid, ch in s.channels.items()}
            out["last_line"] = fox.log_text().strip().splitlines()[-1]
        sub.undeclare()
        session.close()
        return out
    finally:
        for p in reversed(procs):
            p.stop()
        router.close()


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=1000)
    p.add_argument("--rounds", type=int, default=2)
    a = p.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs, {a.ticks} ticks")
    with tempfile.TemporaryDirectory(prefix="bench-foxglove-") as tmp:
        for r in range(a.rounds):
            plain = run_once(a.ticks, Path(tmp), bridge=False)
            fox = run_once(a.ticks, Path(tmp), bridge=True)
            ratio = fox["ticks_per_s"] / plain["ticks_per_s"]
            print(
                f"round {r + 1}: without the bridge {plain['ticks_per_s']:.1f} ticks/s, with it "
                f"{fox['ticks_per_s']:.1f} (ratio {ratio:.3f}); bridge CPU "
                f"{fox['bridge_cpu_ms_per_tick']:.2f} ms/tick; MCAP {fox['bytes'] / 1e6:.2f} MB "
                f"({fox['bytes_per_tick'] / 1e3:.1f} kB/tick), closed {fox['stop_s']:.2f} s "
                f"after SIGTERM"
            )
            print(f"  messages: {fox['topics']}")
            print(f"  {fox['last_line']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
