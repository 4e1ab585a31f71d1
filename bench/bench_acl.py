"""What authentication and access control cost the lock-step rate.

    .venv/bin/python bench/bench_acl.py [--ticks 600] [--warmup 200] [--rounds 3]

Each round starts two ``brooks up --mode lockstep --seed 1 --no-viewer`` stacks one after the
other, each on its own embedded router (free loopback port, private namespace, logs in a
temporary folder): one ``--insecure`` (no authentication, no ACL) and one locked with a fresh
credentials folder (``brooks.bus.auth.create``: user/password login for every process, the
router applying ``auth.acl``). A session of the bench's own (the operator's, on the locked
one) stamps the clock topic: the rate is ``--ticks`` / the wall time between clock tick
``--warmup`` and tick ``--warmup + --ticks``. Rounds alternate which variant goes first.
Prints each run, each round's ratio locked / insecure, and the medians.
"""

from __future__ import annotations

import argparse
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


class Timer:
    """Clock subscriber: the monotonic time at which tick ``start`` and tick ``end`` arrived."""

    def __init__(self, start: int, end: int):
        self.start, self.end = start, end
        self.t0: float | None = None
        self.t1: float | None = None
        self.tick = -1
        self.done = threading.Event()

    def __call__(self, _key, msg: Clock) -> None:
        now = time.monotonic()
        self.tick = max(self.tick, msg.tick)
        if self.t0 is None and msg.tick >= self.start:
            self.t0, self.tick0 = now, msg.tick
        if self.t1 is None and msg.tick >= self.end:
            self.t1, self.tick1 = now, msg.tick
            self.done.set()

    def rate(self) -> float:
        """ticks/s between the two stamps."""
        return (self.tick1 - self.tick0) / (self.t1 - self.t0)


def run_one(workdir: Path, locked: bool, ticks: int, warmup: int, timeout: float) -> float:
    """One lock-step stack, insecure or locked; its ticks/s over ``ticks`` after ``warmup``."""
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
    timer = Timer(warmup, warmup + ticks)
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
    return timer.rate()


def main() -> int:
    """Parse the flags, run the rounds, print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ticks", type=int, default=600, help="timed ticks per run (default 600)")
    p.add_argument("--warmup", type=int, default=200, help="ticks before timing (default 200)")
    p.add_argument("--rounds", type=int, default=3, help="insecure/locked pairs (default 3)")
    p.add_argument("--timeout", type=float, default=180.0, help="s per run before giving up")
    args = p.parse_args()
    rates: dict[str, list[float]] = {"insecure": [], "locked": []}
    ratios = []
    with tempfile.TemporaryDirectory(prefix="bench-acl-") as tmp:
        for r in range(args.rounds):
            order = (False, True) if r % 2 == 0 else (True, False)
            got = {}
            for locked in order:
                tag = "locked" if locked else "insecure"
                got[tag] = run_one(Path(tmp), locked, args.ticks, args.warmup, args.timeout)
                rates[tag].append(got[tag])
                print(f"round {r + 1}: {tag:8s} {got[tag]:7.1f} ticks/s", flush=True)
            ratios.append(got["locked"] / got["insecure"])
            print(f"round {r + 1}: locked / insecure = {ratios[-1]:.3f}", flush=True)
    ins, loc = statistics.median(rates["insecure"]), statistics.median(rates["locked"])
    print(
        f"median over {args.rounds} rounds ({args.ticks} ticks after {args.warmup}): "
        f"insecure {ins:.1f} ticks/s, locked {loc:.1f} ticks/s, "
        f"ratio locked / insecure {statistics.median(ratios):.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
