"""Zenoh limits: what a new sending session and a huge message cost the rest of the bus.

Plain zenoh-python processes over loopback TCP (free port, multicast off, no Brooks service),
so the figures are Zenoh's own. ``--config zenoh`` gives the receivers Zenoh's defaults (plus
Brooks' 2 s lease); ``--config brooks`` gives them ``brooks.bus.zenoh_config`` (its ``LIMITS``).
Either way every receiver process runs with Brooks' ``ZENOH_RUNTIME`` thread layout, as Brooks
processes do (``--runtime zenoh`` drops it; ``--router-runtime`` sets the router's alone). The
sending side always uses Zenoh's defaults: it stands for an outside process, which Brooks
does not configure.

- ``sessions``: a router and a subscriber (client) on ``bench/**``; then N short-lived sending
  processes, each opening a session, putting ``--msgs`` payloads of ``--size`` bytes and
  closing. Prints the subscriber's and the router's RSS (/proc/PID/status VmRSS, MB) after each.
- ``stall``: a router, a heartbeat publisher (one put every 10 ms), a heartbeat subscriber, and
  a "behaviour" that subscribes to ``r0/odom`` and holds a liveliness token; then one session
  puts ``--count`` payloads of ``--size`` bytes on ``r0/odom``. Prints the largest gap between
  heartbeats (s), how many odom payloads arrived, and whether the behaviour's token was lost.

Run: ``.venv/bin/python bench/bench_sessions.py sessions --config zenoh`` (or ``brooks``), and
``.venv/bin/python bench/bench_sessions.py stall --config zenoh``. ``--json`` prints one JSON
object instead (the tests use it).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from brooks import bus  # noqa: E402

ODOM_KEY = "r0/odom"
CFG_ENV = "BROOKS_BENCH_CFG"
"""Extra Zenoh settings (JSON object KEY -> JSON5) for ``--config brooks`` (``--cfg`` flags)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def config(role: str, port: int, which: str) -> zenoh.Config:
    """A router listening on ``port`` or a client of it; ``which``: "brooks" or "zenoh"."""
    endpoint = f"tcp/127.0.0.1:{port}"
    if role == "router":
        b = bus.BusConfig(connect=[], listen=[endpoint], mode="router")
    else:
        b = bus.BusConfig(connect=[endpoint], connect_timeout=10.0)
    if which == "brooks":
        b.overrides = json.loads(os.environ.get(CFG_ENV, "{}"))
        return bus.zenoh_config(b)
    conf = zenoh.Config()  # Zenoh's defaults, with only the endpoints and multicast off
    conf.insert_json5("mode", json.dumps(b.mode))
    key = "listen/endpoints" if role == "router" else "connect/endpoints"
    conf.insert_json5(key, json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(bus.LEASE_MS))
    return conf


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for {pid}")


def counter(session: zenoh.Session, key: str, stats: str) -> list:
    """Count the samples on ``key``; the ``stats`` queryable answers the count."""
    n = [0]

    def on_sample(_sample):
        n[0] += 1

    return [
        session.declare_subscriber(key, on_sample),
        session.declare_queryable(stats, lambda q: q.reply(q.key_expr, str(n[0]))),
    ]


def child(role: str, port: int, which: str, size: int, msgs: int) -> None:
    """One process of the setup; prints "ready", then serves until stdin closes."""
    session = zenoh.open(config(role, port, which))
    keep = []
    if role == "sender":  # a short-lived sending session, then exit
        pub = session.declare_publisher("bench/data", congestion_control=BLOCK, reliability=REL)
        for _ in range(msgs):
            pub.put(bytes(size))
        time.sleep(0.2)
        session.close()
        os._exit(0)
    if role == "sub":
        keep += counter(session, "bench/**", "stats/sub")
    if role == "behaviour":
        keep += counter(session, ODOM_KEY, "stats/odom")
        keep.append(session.liveliness().declare_token("alive/behaviour"))
    if role == "hbsub":
        gaps, last = [], [None]

        def beat(_sample):
            now = time.monotonic()
            if last[0] is not None:
                gaps.append(now - last[0])
            last[0] = now

        def stats(q):
            q.reply(q.key_expr, json.dumps(max(gaps, default=-1.0)))
            gaps.clear()

        keep.append(session.declare_subscriber("hb", beat))
        keep.append(session.declare_queryable("stats/hb", stats))
    if role == "hbpub":
        pub = session.declare_publisher("hb", congestion_control=BLOCK, reliability=REL)

        def loop():
            while True:
                pub.put(b"beat")
                time.sleep(0.01)

        threading.Thread(target=loop, daemon=True).start()
    print("ready", flush=True)
    sys.stdin.read()
    os._exit(0)  # no orderly close: the parent is done measuring


BLOCK = zenoh.CongestionControl.BLOCK
REL = zenoh.Reliability.RELIABLE


class Setup:
    """Child processes of one measurement; receivers get ``which`` config and ``runtime``."""

    def __init__(self, port: int, which: str, runtime: str, router_runtime: str | None = None):
        self.port, self.which, self.runtime = port, which, runtime
        self.router_runtime = router_runtime or runtime
        self.procs: dict[str, subprocess.Popen] = {}

    def env(self, receiver: bool, role: str = "") -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
        runtime = self.router_runtime if role == "router" else self.runtime
        if receiver and runtime == "brooks":
            env["ZENOH_RUNTIME"] = bus.RUNTIME
        return env

    def argv(self, role: str, which: str, size: int = 0, msgs: int = 0) -> list[str]:
        port = str(self.port)
        return [sys.executable, __file__, "_child", role, port, which, str(size), str(msgs)]

    def start(self, *roles: str) -> None:
        for role in roles:
            p = subprocess.Popen(
                self.argv(role, self.which), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                text=True, env=self.env(True, role),
            )  # fmt: skip
            self.procs[role] = p
            if p.stdout.readline().strip() != "ready":
                raise RuntimeError(f"{role} did not start")

    def send(self, size: int, msgs: int) -> None:
        """One short-lived sending process with Zenoh's default config."""
        argv = self.argv("sender", "zenoh", size, msgs)
        subprocess.run(argv, env=self.env(False), timeout=60, check=True, stdout=subprocess.DEVNULL)

    def stop(self) -> None:
        for p in self.procs.values():
            p.stdin.close()
        for p in self.procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def ask(session: zenoh.Session, key: str, tries: int = 5):
    """The answer of the one queryable on ``key``; retried, since a fresh session may not
    have learnt the route yet."""
    for _ in range(tries):
        for reply in session.get(key, timeout=5):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
        time.sleep(1.0)
    raise RuntimeError(f"no reply on {key}")


def sessions(n: int, size: int, msgs: int, which: str, runtime: str) -> dict:
    """RSS of the subscriber and the router, MB: at start and after each sending session."""
    setup = Setup(free_port(), which, runtime)
    try:
        setup.start("router", "sub")
        time.sleep(1.0)
        sub, router = setup.procs["sub"].pid, setup.procs["router"].pid
        rows = [(rss_mb(sub), rss_mb(router))]
        for _ in range(n):
            setup.send(size, msgs)
            time.sleep(0.3)
            rows.append((rss_mb(sub), rss_mb(router)))
        with zenoh.open(config("client", setup.port, which)) as ctl:
            received = ask(ctl, "stats/sub")
    finally:
        setup.stop()
    # growth per session over the last n - 1 sessions: the first one may set up shared state
    per = (rows[-1][0] - rows[1][0]) / max(1, n - 1)
    return {"sub_mb": [r[0] for r in rows], "router_mb": [r[1] for r in rows],
            "received": received, "sent": n * msgs, "sub_growth_per_session_mb": per,
            "router_growth_per_session_mb": (rows[-1][1] - rows[1][1]) / max(1, n - 1)}  # fmt: skip


def stall(count: int, size: int, which: str, runtime: str, wait: float, router_rt=None) -> dict:
    """Largest heartbeat gap (s) around ``count`` puts of ``size`` bytes on r0/odom."""
    setup = Setup(free_port(), which, runtime, router_rt)
    try:
        setup.start("router", "behaviour", "hbsub", "hbpub")
        with zenoh.open(config("client", setup.port, which)) as ctl:
            events = []
            watch = ctl.liveliness().declare_subscriber(
                "alive/**", lambda s: events.append(str(s.kind)), history=True
            )
            time.sleep(2.0)
            ask(ctl, "stats/hb")
            time.sleep(2.0)
            before = ask(ctl, "stats/hb")
            with zenoh.open(config("client", setup.port, "zenoh")) as sender:
                pub = sender.declare_publisher(ODOM_KEY, congestion_control=BLOCK, reliability=REL)
                t0 = time.monotonic()
                for _ in range(count):
                    pub.put(bytes(size))
                put_s = time.monotonic() - t0
                time.sleep(wait)
            after = ask(ctl, "stats/hb")
            odom = ask(ctl, "stats/odom")
            watch.undeclare()
    finally:
        setup.stop()
    return {"max_gap_before_s": before, "max_gap_s": after, "put_s": put_s,
            "odom_received": odom, "sent": count, "size": size,
            "behaviour_token_lost": any("DELETE" in e for e in events)}  # fmt: skip


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "_child":
        role, port, which, size, msgs = sys.argv[2:7]
        child(role, int(port), which, int(size), int(msgs))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["sessions", "stall"])
    ap.add_argument("--config", choices=["brooks", "zenoh"], default="brooks")
    ap.add_argument("--runtime", choices=["brooks", "zenoh"], default="brooks")
    ap.add_argument(
        "--router-runtime", choices=["brooks", "zenoh"], default=None, help="default: --runtime"
    )
    ap.add_argument("--n", type=int, default=10, help="sending sessions (sessions)")
    ap.add_argument("--msgs", type=int, default=5, help="puts per sending session (sessions)")
    ap.add_argument("--count", type=int, default=2, help="puts on r0/odom (stall)")
    ap.add_argument("--size", type=int, default=None, help="payload bytes")
    ap.add_argument("--wait", type=float, default=8.0, help="s to watch after the puts (stall)")
    ap.add_argument(
        "--cfg", action="append", default=[], metavar="KEY:JSON5", help="for --config brooks"
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    os.environ[CFG_ENV] = json.dumps(dict(item.split(":", 1) for item in a.cfg))
    if a.what == "sessions":
        out = sessions(a.n, a.size or (1 << 20), a.msgs, a.config, a.runtime)
    else:
        size = a.size or (10 << 20)
        out = stall(a.count, size, a.config, a.runtime, a.wait, a.router_runtime)
    if a.json:
        print(json.dumps(out))
        return
    rt = f"runtime {a.runtime}, router's {a.router_runtime or a.runtime}"
    print(f"{a.what}: receivers' config {a.config}, {rt}")
    for k, v in out.items():
        if isinstance(v, list):
            v = " ".join(f"{x:.0f}" for x in v)
        elif isinstance(v, float):
            v = f"{v:.3f}"
        print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
