"""Fleet mode against one process per robot and role: process count and the lock-step rate.

    .venv/bin/python bench/bench_fleet.py [--robots 1,10,50] [--layouts fleet,per-robot]
        [--ticks 300] [--no-mapper] [--keep DIR]

For each robot count and layout, one lock-step ``brooks run`` (seed 1, avoid, follow, wander,
the mapper unless ``--no-mapper``) of ``--ticks`` ticks, on a 20 x 16 m box with four 1 m boxes
in it (written by the bench: the 8 x 6 m arena holds only 33 PeopleBots), the robots placed from
(3, 3) outwards as the simulator does, with ``--lockstep-timeout 20`` (a tick waits up to 20 s
for its commands, so the load stalls a run rather than failing it). Printed per run: the
processes the supervisor ran (from the service table, checked against the log files the run
wrote, one per child), the rate (ticks / ``wall_time_s`` of its metrics.json: from the resume to
the last tick, start-up excluded) and robot-ticks/s, the whole run's wall time (start-up
included), its CPU (user + system of ``brooks run`` and every process under it, ``os.wait4``)
per robot-tick, the ticks with no command (summed over the robots; 0 means every robot commanded
every tick), the load average before the run, and the CPU seconds of each role's processes
(sampled from ``/proc`` every 0.5 s, so the last half second of each is missing).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks.launch.table import StackOptions, build_table  # noqa: E402

WORLD = """2D-Map
NumLines: 8
Cairn: RobotHome 3000 3000 0 "" ICON "Home"
LINES
0 0 20000 0
20000 0 20000 16000
20000 16000 0 16000
0 16000 0 0
"""
BOX_CORNERS = ((12000, 4000), (15000, 10000), (6000, 12000), (16000, 2000))
"""mm: the lower-left corners of the four 1 m boxes."""


def write_world(path: Path) -> Path:
    """The bench's world as a MobileSim .map file at ``path``."""
    lines = []
    for x, y in BOX_CORNERS:
        c = [(x, y), (x + 1000, y), (x + 1000, y + 1000), (x, y + 1000)]
        lines += [f"{a[0]} {a[1]} {b[0]} {b[1]}" for a, b in zip(c, c[1:] + c[:1], strict=True)]
    text = WORLD.replace("NumLines: 8", f"NumLines: {4 + len(lines)}")
    path.write_text(text + "\n".join(lines) + "\nDATA\n")
    return path


def processes(robots: int, layout: str, mapper: bool) -> int:
    """The children the supervisor runs for this stack: the ungrouped rows plus one per group."""
    table = build_table(replace(StackOptions(), robots=robots, layout=layout, mapper=mapper))
    table = [s for s in table if s.kind != "viewer"]
    return len([s for s in table if not s.group]) + len({s.group for s in table if s.group})


TICK_S = os.sysconf("SC_CLK_TCK")


def sample_children(parent: int, cpu: dict) -> None:
    """Note user + system CPU seconds of every child of ``parent`` (the supervisor's), by pid,
    with the role it runs (``brooks fleet follow`` -> "follow", ``brooks arbiter`` -> "arbiter")."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) != parent:
                continue
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        words = [a.decode() for a in argv[3:6]]  # python -m brooks CMD ...
        role = words[0] if words else "?"
        if role == "fleet" and len(words) > 1:
            role = words[2] if words[1] == "behaviour" and len(words) > 2 else words[1]
        elif role == "behaviour" and len(words) > 1:
            role = words[1]
        pid = int(entry.name)
        if pid in cpu and not words:  # exited (a zombie has no command line): keep its role
            role = cpu[pid][0]
        cpu[pid] = (role, (int(fields[11]) + int(fields[12])) / TICK_S)


def by_role(cpu: dict) -> dict:
    """CPU seconds per role, summed over its processes (the last sample of each)."""
    out: dict[str, float] = {}
    for role, seconds in cpu.values():
        out[role] = round(out.get(role, 0.0) + seconds, 1)
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def one_run(robots: int, layout: str, ticks: int, mapper: bool, out: Path, world: Path) -> dict:
    """One lock-step ``brooks run``; its figures."""
    load = os.getloadavg()[0]
    args = [sys.executable, "-m", "brooks", "run", "--out", str(out), "--robots", str(robots)]
    args += ["--layout", layout, "--ticks", str(ticks), "--seed", "1", "--mode", "lockstep"]
    args += ["--map", str(world), "--lockstep-timeout", "20"]
    args += ["--no-mapper"] if not mapper else []
    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "stderr.txt", "wb") as err:
        proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        cpu: dict[int, tuple[str, float]] = {}
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            sample_children(proc.pid, cpu)
            time.sleep(0.5)
    wall = time.monotonic() - t0
    metrics_path = out / "metrics.json"
    m = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    logs = len(list((out / "logs").glob("*.log")))
    rate = m["ticks"] / m["wall_time_s"] if m.get("wall_time_s") else 0.0
    return {
        "robots": robots,
        "layout": layout,
        "exit": os.waitstatus_to_exitcode(status),
        "processes": processes(robots, layout, mapper),
        "log_files": logs,
        "ticks_per_s": round(rate, 1),
        "robot_ticks_per_s": round(rate * robots, 1),
        "run_wall_s": round(wall, 1),
        "cpu_ms_per_robot_tick": round(
            1000 * (usage.ru_utime + usage.ru_stime) / (ticks * robots), 2
        ),
        "ticks_without_command": m.get("ticks_without_command"),
        "load_before": round(load, 1),
        "cpu_s_by_role": by_role(cpu),
        "stderr": (out / "stderr.txt").read_text(errors="replace").strip()[-300:],
    }


def main() -> int:
    """Run the grid of robot counts and layouts; print one JSON line per run."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", default="1,10,50")
    p.add_argument("--layouts", default="fleet,per-robot")
    p.add_argument("--ticks", type=int, default=300)
    p.add_argument("--no-mapper", action="store_true")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep each run's output here")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as scratch:
        tmp = args.keep or scratch
        Path(tmp).mkdir(parents=True, exist_ok=True)
        world = write_world(Path(tmp) / "fleet-world.map")
        for n in (int(v) for v in args.robots.split(",")):
            for layout in args.layouts.split(","):
                out = Path(tmp) / f"{layout}-{n}"
                row = one_run(n, layout, args.ticks, not args.no_mapper, out, world)
                print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
