"""Map store figures: file bytes per batch, append cost, and the reload at start (read plus
``Mapper.preload``, which rebuilds the lines) for 10,000 and 100,000 points.

    .venv/bin/python bench/bench_store.py

The points lie on a 12 m square's walls with 1 cm noise, in batches of five (the default).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from brooks.services.mapper.core import Mapper, MapperOptions
from brooks.services.mapper.store import MapStore

from brooks.messages import MapPoints, RobotInfo
from brooks.robots import PEOPLEBOT


def square(n: int, rng) -> list[float]:
    t, side = rng.uniform(0, 12, n), rng.integers(0, 4, n)
    x = np.select([side == 0, side == 1, side == 2], [t, 12.0, t], 0.0)
    y = np.select([side == 0, side == 1, side == 2], [0.0, t, 12.0], t)
    xy = np.column_stack((x, y)) + rng.normal(0, 0.01, (n, 2))
    return xy.ravel().tolist()


def main() -> None:
    m = PEOPLEBOT
    info = RobotInfo(
        "r0", m.name, m.radius, m.wheelbase, m.wheel_radius, m.ticks_per_rev, m.max_vel,
        m.max_rot_vel, [s[0] for s in m.sonar], [s[1] for s in m.sonar],
        [s[2] for s in m.sonar], 5.0, 1.0, 2.0, 0.0,
    )  # fmt: skip
    rng = np.random.default_rng(1)
    for n in (10_000, 100_000):
        xy = square(n, rng)
        batches = [
            MapPoints("r0", k, 0.1 * k, k, xy[10 * k : 10 * k + 10], 7) for k in range(n // 5)
        ]
        path = Path(tempfile.mkdtemp()) / "m.map"
        store = MapStore(path, "r0")
        store.open()
        t0 = time.perf_counter()
        for b in batches:
            store.append(b)
        t1 = time.perf_counter()
        store.close()
        found = MapStore(path, "r0").open()
        t2 = time.perf_counter()
        mapper = Mapper(info, MapperOptions())
        mapper.preload(found.batches)
        t3 = time.perf_counter()
        size = path.stat().st_size
        print(
            f"{n} points: {size} bytes ({size / len(batches):.0f} per batch), append "
            f"{1e6 * (t1 - t0) / len(batches):.1f} us per batch, reload {t2 - t1:.3f} s read + "
            f"{t3 - t2:.3f} s preload ({len(mapper.lines.lines)} lines)"
        )


if __name__ == "__main__":
    main()
