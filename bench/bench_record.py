"""What recording costs the lock-step rate: ``brooks run`` with and without ``--record``.

    .venv/bin/python bench/bench_record.py [--ticks 1000] [--pairs 3] [--no-mapper]

Each pair is two lock-step runs of the same stack (arena, seed 1, avoid, follow, wander, the
mapper unless ``--no-mapper``): one plain, one with ``--record`` (the recorder row, `brooks
record` of every key, writing OUT/recording.mcap), in alternating order so a drift in the
machine's load hits both alike. The rate is ticks / ``wall_time_s`` from each run's
metrics.json (the experiment's own clock: from the resume to the last tick, start-up excluded).
Printed: each run's rate, the recording's size and message count, the median rate of each side
and their ratio (recorded / plain), and the load average at the start and end.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks.recording import open_recording  # noqa: E402


def one_run(out: Path, ticks: int, record: bool, mapper: bool) -> dict:
    """One ``brooks run``; its rate (ticks/s) and, recorded, the file's size and count."""
    args = [sys.executable, "-m", "brooks", "run", "--ticks", str(ticks), "--seed", "1"]
    args += ["--mode", "lockstep", "--out", str(out)]
    if not mapper:
        args.append("--no-mapper")
    if record:
        args.append("--record")
    proc = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=900)
    if proc.returncode != 0:
        raise SystemExit(f"brooks run failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    m = json.loads((out / "metrics.json").read_text())
    row = {"record": record, "rate": ticks / m["wall_time_s"], "wall_s": m["wall_time_s"]}
    if record:
        path = out / "recording.mcap"
        rec = open_recording(path)
        row["messages"], row["mb"] = rec.count, path.stat().st_size / 1e6
    return row


def main() -> int:
    """Run the pairs and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ticks", type=int, default=1000)
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--no-mapper", action="store_true")
    a = p.parse_args()
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-record-") as tmp:
        for i in range(a.pairs):
            order = (False, True) if i % 2 == 0 else (True, False)
            for record in order:
                out = Path(tmp) / f"{i}-{int(record)}"
                row = one_run(out, a.ticks, record, not a.no_mapper)
                rows.append(row)
                extra = f", {row['messages']} messages, {row['mb']:.2f} MB" if record else ""
                side = "recorded" if record else "plain   "
                print(f"pair {i} {side}: {row['rate']:7.1f} ticks/s{extra}", flush=True)
    plain = statistics.median(r["rate"] for r in rows if not r["record"])
    recorded = statistics.median(r["rate"] for r in rows if r["record"])
    load1 = os.getloadavg()
    print(
        f"ticks {a.ticks}, mapper {'off' if a.no_mapper else 'on'}: median plain {plain:.1f} "
        f"ticks/s, recorded {recorded:.1f} ticks/s, ratio {recorded / plain:.3f}"
    )
    print(f"load average {load0[0]:.2f} at the start, {load1[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
