"""What behaviour reports cost on the wire: encoded bytes of a Desire and an ArbiterStatus with
and without ``report`` (docs/protocol.md, "Behaviour reports").

    .venv/bin/python bench/bench_report_size.py

The messages are those of tick 1234 of a run: follow's FOLLOW desire with ``vel`` and
``heading`` (and its ``error_m``), and a status of four rows (avoid, follow, wander, cruise) of
which avoid and follow report one number each.
"""

from __future__ import annotations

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


def main() -> None:
    """Print the sizes, bytes."""
    size = lambda m: len(codec.encode(m))  # noqa: E731
    print(f"Desire, empty report: {size(desire([]))} B")
    print(f"Desire, error_m: {size(desire([Metric('error_m', -0.0412345678)]))} B")
    full = [Metric(f"m{i}_" + "x" * 29, 1000.0 + i) for i in range(8)]
    print(f"Desire, 8 numbers with 32-character names: {size(desire(full))} B")
    print(f"ArbiterStatus, 4 rows, no reports: {size(status(False))} B")
    print(f"ArbiterStatus, 4 rows, 2 reporting: {size(status(True))} B")


if __name__ == "__main__":
    main()
