"""What recording costs the lock-step rate: ``brooks run`` with and without ``--record``.

    .venv/bin/python bench/bench_record.py [--ticks 1000] [--pairs 3] [--no-mapper]

Each pair is two lock-step runs of the same stack (arena, seed 1, avoid, follow, wander, the
mapper unless ``--no-mapper``): one plain, one with ``--record`` (the recorder row, `brooks
record` of every key, writing OUT/recording.mcap), in alternating order so a drift in the
machine's load hits both alike. The rate is ticks / ``wall_time_s`` from each run's
metrics.json (the experiment's own clock: from the resume to the last tick, start-up excluded).
Printed: each run's rate and CPU (user + system of every process of the run, start-up
included: ``RUSAGE_CHILDREN``, since the supervisor reaps its children), the recording's size
and message count, the median rate and CPU of each side and their ratio and difference, and
the load average at the start and end. The recorder's own CPU (its process, start-up
included) is the last figure of its closing line in OUT/logs/recorder.log.

On a shared, loaded machine the rates move by +-20 % from run to run, more than recording
costs, so the bench also times the recorder's own work, which load barely changes: the last
recording's messages written again through ``RecordingWriter`` in this process (decode check,
MCAP framing, LZ4), CPU time per message and per tick. The recorder's Zenoh side (one callback
and queue hand-off per sample) is not in that figure.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks.recording import RecordingWriter, open_recording  # noqa: E402


def writer_cost(path: Path, out: Path, repeat: int = 3) -> tuple[float, int]:
    """CPU s to write ``path``'s messages again through ``RecordingWriter`` (best of
    ``repeat``), and how many messages that is."""
    rec = open_recording(path)
    items = [(f"{rec.namespace}/{m.key}", m.payload, m.log_time, m.kind) for m in rec.messages()]
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        w = RecordingWriter(out, rec.namespace)
        for key, payload, log_time, kind in items:
            w.add(key, payload, log_time, kind)
        w.finish()
        best = min(best, time.process_time() - t0)
    return best, len(items)


def one_run(out: Path, ticks: int, record: bool, mapper: bool) -> dict:
    """One ``brooks run``; its rate (ticks/s) and, recorded, the file's size and count."""
    args = [sys.executable, "-m", "brooks", "run", "--ticks", str(ticks), "--seed", "1"]
    args += ["--mode", "lockstep", "--out", str(out)]
    if not mapper:
        args.append("--no-mapper")
    if record:
        args.append("--record")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=900)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"brooks run failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    m = json.loads((out / "metrics.json").read_text())
    row = {"record": record, "rate": ticks / m["wall_time_s"], "cpu_s": cpu}
    if record:
        path = out / "recording.mcap"
        rec = open_recording(path)
        row["messages"], row["mb"] = rec.count, path.stat().st_size / 1e6
        last = (out / "logs" / "recorder.log").read_text().strip().splitlines()[-1]
        row["recorder_cpu_s"] = float(last.rsplit("; ", 1)[1].split()[0])  # "; 1.23 s CPU"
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
    last = None
    with tempfile.TemporaryDirectory(prefix="bench-record-") as tmp:
        for i in range(a.pairs):
            order = (False, True) if i % 2 == 0 else (True, False)
            for record in order:
                out = Path(tmp) / f"{i}-{int(record)}"
                row = one_run(out, a.ticks, record, not a.no_mapper)
                rows.append(row)
                if record:
                    last = out / "recording.mcap"
                extra = (
                    f", {row['messages']} messages, {row['mb']:.2f} MB, recorder process "
                    f"{row['recorder_cpu_s']:.2f} s CPU"
                    if record
                    else ""
                )
                side = "recorded" if record else "plain   "
                print(
                    f"pair {i} {side}: {row['rate']:7.1f} ticks/s, {row['cpu_s']:6.2f} s CPU"
                    f"{extra}",
                    flush=True,
                )
        cpu, n = writer_cost(last, Path(tmp) / "again.mcap")
    plain = statistics.median(r["rate"] for r in rows if not r["record"])
    recorded = statistics.median(r["rate"] for r in rows if r["record"])
    load1 = os.getloadavg()
    cpu_plain = statistics.median(r["cpu_s"] for r in rows if not r["record"])
    cpu_rec = statistics.median(r["cpu_s"] for r in rows if r["record"])
    print(
        f"ticks {a.ticks}, mapper {'off' if a.no_mapper else 'on'}: median plain {plain:.1f} "
        f"ticks/s, recorded {recorded:.1f} ticks/s, ratio {recorded / plain:.3f}"
    )
    print(
        f"CPU of a whole run (every process, start-up included): median plain {cpu_plain:.2f} "
        f"s, recorded {cpu_rec:.2f} s, +{cpu_rec - cpu_plain:.2f} s "
        f"({(cpu_rec - cpu_plain) / a.ticks * 1e3:.2f} ms per tick)"
    )
    print(
        f"recorder's writer: {cpu:.3f} s CPU for {n} messages, {cpu / n * 1e6:.1f} us per "
        f"message, {cpu / a.ticks * 1e3:.3f} ms per tick"
    )
    print(f"load average {load0[0]:.2f} at the start, {load1[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
