"""The helper processes of ``bench_control.py``, each this file run as ``--role ROLE``.

- ``probe``: stamps the arrival of r0's sonar, desires and cmd (CLOCK_MONOTONIC ns).
- ``timed-sim``: the real sim service with test-side wrappers that stamp each Sonar publish,
  each Command's arrival in the sim's Zenoh handler, and each ``Simulator.step``.
- ``ping`` / ``pong``: a raw Zenoh round trip with a ~300-byte msgpack payload.
"""

from __future__ import annotations

import argparse
import json
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from brooks import bus  # noqa: E402


# --- helper processes -------------------------------------------------------------------------
def spawn_role(role: str, args: list[str], log: Path) -> subprocess.Popen:
    """This file as a subprocess in ``role``; its stdout is a pipe (a ``ready`` line, results)."""
    return subprocess.Popen(
        [sys.executable, __file__, "--role", role, *args],
        stdout=subprocess.PIPE,
        stderr=open(log, "ab"),
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )


def stop_proc(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def _stop_on_sigterm() -> threading.Event:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    return stop


def role_probe(cfg: bus.BusConfig, out: str) -> None:
    """Stamp the arrival of r0's sonar, desires and cmd; write them to ``out`` on SIGTERM."""
    stop = _stop_on_sigterm()
    rows: list[tuple[int, str, int]] = []  # (monotonic ns, kind, tick); append is thread-safe

    def handler(kind):
        def on(sample):
            now = time.monotonic_ns()
            name = kind or str(sample.key_expr).rsplit("/", 1)[-1]
            rows.append((now, name, msgpack.unpackb(sample.payload.to_bytes())["tick"]))

        return on

    keys = cfg.keys
    with bus.open_session(cfg) as session:
        subs = [
            session.declare_subscriber(keys.sonar("r0"), handler("sonar")),
            session.declare_subscriber(keys.cmd("r0"), handler("cmd")),
            session.declare_subscriber(keys.desires("r0"), handler(None)),
        ]
        print("ready", flush=True)
        stop.wait()
        for s in subs:
            s.undeclare()
    Path(out).write_text(json.dumps(rows))


def role_timed_sim(out: str, sim_args: list[str]) -> int:
    """The real sim service, stamping each Sonar publish and each Command's arrival."""
    from brooks.services.sim import service
    from brooks.services.sim.simulator import Simulator

    from brooks.messages import Sonar

    sent: dict[int, int] = {}  # tick -> ns just before the sonar put
    got: dict[int, int] = {}  # tick -> ns the first command for it reached the sim's handler
    steps: dict[int, int] = {}  # tick stepped from -> ns Simulator.step took
    plain_put, plain_inbox, plain_step = bus.put, bus.Inbox, Simulator.step

    def step(self, *args, **kwargs):
        t0, tick = time.monotonic_ns(), self.tick
        out = plain_step(self, *args, **kwargs)
        steps[tick] = time.monotonic_ns() - t0
        return out

    def put(pub, msg):
        if isinstance(msg, Sonar):
            sent.setdefault(msg.tick, time.monotonic_ns())
        plain_put(pub, msg)

    class TimedInbox(plain_inbox):
        def __call__(self, sample):
            now = time.monotonic_ns()
            super().__call__(sample)
            try:
                got.setdefault(msgpack.unpackb(sample.payload.to_bytes())["tick"], now)
            except Exception:
                pass

    bus.put, bus.Inbox, Simulator.step = put, TimedInbox, step
    code = service.cli(sim_args)
    Path(out).write_text(json.dumps({"sent": sent, "got": got, "steps": steps}))
    return code


def payload(seq: int) -> bytes:
    """A ~300-byte msgpack map, about a Sonar message's size."""
    return msgpack.packb({"type": "Ping", "seq": seq, "t": time.time(), "ranges": [1.5] * 28})


def role_pong(cfg: bus.BusConfig) -> None:
    """Decode every ping and publish it back; like a service, the callback only queues."""
    stop = _stop_on_sigterm()
    q: queue.SimpleQueue = queue.SimpleQueue()
    with bus.open_session(cfg) as session:
        sub = session.declare_subscriber(f"{cfg.namespace}/bench/ping", q.put)
        pub = bus.publisher(session, f"{cfg.namespace}/bench/pong")
        print("ready", flush=True)
        while not stop.is_set():
            try:
                sample = q.get(timeout=0.1)
            except queue.Empty:
                continue
            pub.put(msgpack.packb(msgpack.unpackb(sample.payload.to_bytes())))
        sub.undeclare()


def role_ping(cfg: bus.BusConfig, n: int) -> None:
    """``n`` round trips pub -> pong -> sub; prints the round-trip times in ns as JSON."""
    with bus.open_session(cfg) as session:
        q: queue.SimpleQueue = queue.SimpleQueue()
        sub = session.declare_subscriber(f"{cfg.namespace}/bench/pong", q.put)
        pub = bus.publisher(session, f"{cfg.namespace}/bench/ping")
        rtts = []
        for seq in range(n + 200):
            t0 = time.monotonic_ns()
            pub.put(payload(seq))
            msg = msgpack.unpackb(q.get(timeout=10).payload.to_bytes())
            if msg["seq"] == seq and seq >= 200:
                rtts.append(time.monotonic_ns() - t0)
            time.sleep(0.0005)
        sub.undeclare()
    print(json.dumps(rtts), flush=True)


def role_main(argv: list[str]) -> int:
    role, rest = argv[0], argv[1:]
    if role == "timed-sim":
        return role_timed_sim(rest[0], rest[2:])  # OUT -- SIM ARGS
    p = argparse.ArgumentParser()
    p.add_argument("positional", nargs="*")
    bus.add_bus_args(p)
    a = p.parse_args(rest)
    cfg = bus.bus_from_args(a, p)
    if role == "probe":
        role_probe(cfg, a.positional[0])
    elif role == "pong":
        role_pong(cfg)
    elif role == "ping":
        role_ping(cfg, int(a.positional[0]))
    return 0


if __name__ == "__main__":
    sys.exit(role_main(sys.argv[2:] if sys.argv[1:2] == ["--role"] else sys.argv[1:]))
