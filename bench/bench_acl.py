"""What authentication and access control cost the lock-step rate.

    .venv/bin/python bench/bench_acl.py [--ticks 600] [--warmup 200] [--rounds 3]

Each round starts two ``brooks up --mode lockstep --seed 1 --no-viewer`` stacks one after the
other, each on its own embedded router (free loopback port, private namespace, logs in a
temporary folder): one ``--insecure`` (no authentication, no ACL) and one locked with a fresh
credentials folder (``brooks.bus.auth.create``: user/password login for every process, the
router applying ``auth.acl``). A session of the bench's own (the operator's, on the locked
one) stamps the clock topic: the rate is ``--ticks`` / the wall time between clock tick
``--warmup`` and tick ``--warmup + --ticks``. Rounds alternate which variant goes first.
Beside the rate, the CPU (user + system, ``/proc``) that ``brooks up`` and all its
descendants (the embedded router, every service) used per tick over the same ticks: less
sensitive to other load than the rate. Prints each run, each round's ratio locked /
insecure, and the medians.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks import bus  # noqa: E402
from brooks.messages import Clock  # noqa: E402
from brooks.procs import free_port  # noqa: E402

TICK_HZ = os.sysconf("SC_CLK_TCK")


def tree(pid: int) -> list[int]:
    """``pid`` and all its descendants (``/proc/PID/task/TID/children``)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    todo += [int(c) for c in f.read().split()]
        except OSError:
            continue
    return out


def cpu_s(pid: int) -> float:
    """s of CPU (user + system) used so far by ``pid`` and its living descendants."""
    total = 0
    for p in tree(pid):
        try:
            with open(f"/proc/{p}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / TICK_HZ


class Timer:
    """Clock subscriber: the monotonic time at which tick ``start`` and tick ``end`` arrived."""

    def __init__(self, start: int, end: int, pid: int):
        self.start, self.end, self.pid = start, end, pid
        self.t0: float | None = None
        self.t1: float | None = None
        self.cpu0 = self.cpu1 = 0.0
        self.tick = -1
        self.done = threading.Event()

    def __call__(self, _key, msg: Clock) -> None:
        now = time.monotonic()
        self.tick = max(self.tick, msg.tick)
        if self.t0 is None and msg.tick >= self.start:
            self.t0, self.tick0, self.cpu0 = now, msg.tick, cpu_s(self.pid)
        if self.t1 is None and msg.tick >= self.end:
            self.t1, self.tick1, self.cpu1 = now, msg.tick, cpu_s(self.pid)
            self.done.set()

    def rate(self) -> float:
        """ticks/s between the two stamps."""
        return (self.tick1 - self.tick0) / (self.t1 - self.t0)

    def cpu_ms(self) -> float:
        """ms of CPU per tick, the whole stack (brooks up, its router, every service)."""
        return 1000 * (self.cpu1 - self.cpu0) / (self.tick1 - self.tick0)


def run_one(workdir: Path, locked: bool, ticks: int, warmup: int, timeout: float) -> Timer:
    """One lock-step stack, insecure or locked, timed over ``ticks`` after ``warmup``."""
    port, ns = free_port(), f"bench{uuid.uuid4().hex[:6]}"
    tag = "locked" if locked else "insecure"
    run_dir = workdir / f"{tag}-{ns}"
    run_dir.mkdir(parents=True)
    argv = [sys.executable, "-m", "brooks", "up", "--mode", "lockstep", "--seed", "1"]
    argv += ["--no-viewer", "--port", str(port), "--namespace", ns, "--log-dir", str(run_dir)]
    creds = None
    if locked:
        creds = str(bus.auth.create(run_dir / "credentials"))
        argv += ["--credentials", creds]
    else:
        argv += ["--insecure"]
    with open(run_dir / "up.log", "wb") as log:
        proc = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
        )
    timer = Timer(warmup, warmup + ticks, proc.pid)
    try:
        config = bus.client_bus(port, ns, creds, "operator" if locked else "")
        with bus.open_session(config) as session:
            sub = session.declare_subscriber(
                config.keys.clock(), bus.Inbox(Clock, on_message=timer)
            )
            if not timer.done.wait(timeout):
                tail = (run_dir / "up.log").read_text(errors="replace")[-2000:]
                raise SystemExit(f"{tag}: clock at tick {timer.tick} after {timeout:.0f} s\n{tail}")
            sub.undeclare()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
    return timer


def main() -> int:
    """Parse the flags, run the rounds, print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ticks", type=int, default=600, help="timed ticks per run (default 600)")
    p.add_argument("--warmup", type=int, default=200, help="ticks before timing (default 200)")
    p.add_argument("--rounds", type=int, default=3, help="insecure/locked pairs (default 3)")
    p.add_argument("--timeout", type=float, default=180.0, help="s per run before giving up")
    args = p.parse_args()
    rates: dict[str, list[float]] = {"insecure": [], "locked": []}
    cpu: dict[str, list[float]] = {"insecure": [], "locked": []}
    ratios = []
    with tempfile.TemporaryDirectory(prefix="bench-acl-") as tmp:
        for r in range(args.rounds):
            order = (False, True) if r % 2 == 0 else (True, False)
            got = {}
            for locked in order:
                tag = "locked" if locked else "insecure"
                timer = run_one(Path(tmp), locked, args.ticks, args.warmup, args.timeout)
                got[tag] = timer.rate()
                rates[tag].append(got[tag])
                cpu[tag].append(timer.cpu_ms())
                print(
                    f"round {r + 1}: {tag:8s} {got[tag]:7.1f} ticks/s, "
                    f"{cpu[tag][-1]:.2f} ms CPU/tick (load {os.getloadavg()[0]:.1f})",
                    flush=True,
                )
            ratios.append(got["locked"] / got["insecure"])
            print(f"round {r + 1}: locked / insecure = {ratios[-1]:.3f}", flush=True)
    ins, loc = statistics.median(rates["insecure"]), statistics.median(rates["locked"])
    cpu_ins, cpu_loc = statistics.median(cpu["insecure"]), statistics.median(cpu["locked"])
    print(
        f"median over {args.rounds} rounds ({args.ticks} ticks after {args.warmup}): "
        f"insecure {ins:.1f} ticks/s, locked {loc:.1f} ticks/s, "
        f"ratio locked / insecure {statistics.median(ratios):.3f}; CPU per tick insecure "
        f"{cpu_ins:.2f} ms, locked {cpu_loc:.2f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
