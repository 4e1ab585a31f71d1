"""What behaviour reports cost on the wire: encoded bytes of a Desire and an ArbiterStatus with
and without ``report`` (docs/protocol.md, "Behaviour reports"); with a recording, what the
behaviours reported in it.

    .venv/bin/python bench/bench_report_size.py
    .venv/bin/python bench/bench_report_size.py --recording DIR/recording.mcap

The messages are those of tick 1234 of a run: follow's FOLLOW desire with ``vel`` and
``heading`` (and its ``error_m``), and a status of four rows (avoid, follow, wander, cruise) of
which avoid and follow report one number each.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
from mcap.reader import make_reader

from brooks import codec
from brooks.messages import ArbiterStatus, BehaviourStatus, Channel, Command, Desire, Metric

ROWS = (
    ("avoid", 70, "nearest_m"),
    ("follow", 60, "error_m"),
    ("wander", 50, ""),
    ("cruise", 10, ""),
)
"""(name, priority, the number it reports or "") of the status rows."""


def desire(report: list[Metric]) -> Desire:
    """follow's desire for tick 1234 with this report."""
    return Desire(
        "r0", "follow", 1234, 123.4, 60, "FOLLOW", vel=Channel(0.15), heading=Channel(0.02),
        epoch=123456789, report=report,
    )  # fmt: skip


def status(reporting: bool) -> ArbiterStatus:
    """The tick's status; ``reporting``: avoid's and follow's rows carry one number each."""
    rows = [
        BehaviourStatus(
            n,
            p,
            "STATE",
            True,
            True,
            True,
            False,
            report=[Metric(m, 0.4123456)] if m and reporting else [],
        )  # fmt: skip
        for n, p, m in ROWS
    ]
    cmd = Command("r0", 1234, 123.4, 0.15, heading=0.02, source="arbiter", epoch=123456789)
    return ArbiterStatus("r0", 1234, 123.4, "follow", rows, cmd, epoch=123456789)


def sizes() -> None:
    """Print the sizes, bytes."""
    size = lambda m: len(codec.encode(m))  # noqa: E731
    print(f"Desire, empty report: {size(desire([]))} B")
    print(f"Desire, error_m: {size(desire([Metric('error_m', -0.0412345678)]))} B")
    full = [Metric(f"m{i}_" + "x" * 29, 1000.0 + i) for i in range(8)]
    print(f"Desire, 8 numbers with 32-character names: {size(desire(full))} B")
    print(f"ArbiterStatus, 4 rows, no reports: {size(status(False))} B")
    print(f"ArbiterStatus, 4 rows, 2 reporting: {size(status(True))} B")


def recorded(path: str) -> None:
    """Print, per (behaviour, number), how many statuses of a recording carry it and its range;
    for follow's error_m also the mean and 95th percentile of its magnitude, m."""
    values = collections.defaultdict(list)
    n = 0
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            msg = codec.decode(message.data)
            if isinstance(msg, ArbiterStatus):
                n += 1
                for b in msg.behaviours:
                    for m in b.report:
                        values[(b.name, m.name)].append(m.value)
    print(f"{n} statuses")
    for (name, metric), v in sorted(values.items()):
        a = np.asarray(v)
        line = f"{name}.{metric}: {len(a)} statuses, min {a.min():.3f} max {a.max():.3f}"
        if metric == "error_m":
            mag = np.abs(a)
            line += f", |value| mean {mag.mean():.4f} p95 {np.percentile(mag, 95):.4f}"
        print(line)


def main() -> None:
    """The sizes, or a recording's reports with ``--recording``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", help="a brooks run --record recording.mcap")
    args = parser.parse_args()
    if args.recording:
        recorded(args.recording)
    else:
        sizes()


if __name__ == "__main__":
    main()
