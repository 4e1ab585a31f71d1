"""``brooks replay FILE.mcap [--speed X | --lockstep] [--keys PATTERN]``: a recording, live again.

It publishes the recorded payloads, byte for byte, on their keys under this replay's namespace
(the recording's own namespace is replaced), and serves the recorded replies of the
simulator's queryables (``world``, ``<robot>/info``; ``--no-serve`` leaves them to a live
simulator), so a fresh mapper, the dashboard or ``brooks run``'s metrics work from a recording
as they do live.

- ``--speed X`` (default 1): the recorded receive times, scaled by 1/X.
- ``--lockstep``: flow control by acknowledgement, so that a consumer's results repeat. The
  recording is cut into ticks at the simulator's messages (a new ``(epoch, tick)`` of an
  ``Odom``, ``Sonar``, ``Truth`` or ``Clock`` starts a tick). The consumer is a per-robot
  service (``--consumer``, default ``mapper``: it holds ``<ns>/alive/mapper.<robot>``) that
  answers each tick k of a robot on ``<ns>/<robot>/<ack>`` (``--ack``, default ``map/pose``)
  with a message of tick k. The replay waits until every recorded robot's consumer is live
  (``--wait`` s), then publishes tick k+1 only once each live consumer has answered tick k,
  or ``--lockstep-timeout`` s passed (counted as late; exit 1 if any was). The consumer's own
  keys are not replayed, since it makes them afresh: those in the ack's folder (``*/map/**``
  for ``map/pose``: the recorded mapper's points and lines too), or the ack key alone when it
  has no folder.

Every payload is checked with the codec before it goes out (a file written by another tool
may hold anything): one that does not decode, or is not its channel's message class, is counted
and dropped, and the counts are in the last line. The replay logs in as the simulator (the
credentials ``brooks up`` made are found as ``brooks ps`` finds them; on a locked router only
the simulator's keys get through). Missing file or a bad flag: exit 2; a
damaged or foreign file, or no router: one line, exit 1.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from collections import Counter

import zenoh

from brooks import bus, node
from brooks.codec import DecodeError, decode
from brooks.launch.record import CONNECT_TIMEOUT_S, parse_keys
from brooks.logs import clip
from brooks.recording import (
    PUB,
    REPLY,
    Recorded,
    Recording,
    RecordingError,
    open_recording,
    reason,
)

log = logging.getLogger("brooks.replay")

SIM_TYPES = frozenset({"Odom", "Sonar", "Truth", "Clock"})
"""Message classes whose ``(epoch, tick)`` cut a recording into ticks (the simulator's)."""
SERVED_TYPES = frozenset({"WorldInfo", "RobotInfo"})
"""Recorded replies the replay serves on their keys (the simulator's read-only queryables)."""
TOKEN = "replay"
"""The process token ``<ns>/alive/replay``."""


def tick_of(msg) -> tuple[int, int, str] | None:
    """``(epoch, tick, robot)`` of a simulator message (robot "" for a Clock), else None."""
    if type(msg).__name__ not in SIM_TYPES:
        return None
    return msg.epoch, msg.tick, getattr(msg, "robot", "")


def consumer_keys(namespace: str, ack: str) -> str:
    """The keys a lock-step replay leaves to its consumer: the ack's folder under every robot
    (``<ns>/*/map/**`` for ``map/pose``), or ``<ns>/*/<ack>`` for an ack without one."""
    folder, slash, _ = ack.rpartition("/")
    return f"{namespace}/*/{folder}/**" if slash else f"{namespace}/*/{ack}"


def chosen(key: str, namespace: str, patterns: list[str], skip: list[str]) -> bool:
    """Is ``key`` (relative to ``namespace``) covered by ``patterns`` and by none of ``skip``?"""
    k = zenoh.KeyExpr(f"{namespace}/{key}")
    if not any(zenoh.KeyExpr(p).includes(k) for p in patterns):
        return False
    return not any(zenoh.KeyExpr(s).intersects(k) for s in skip)


class Acks:
    """The consumer's answers: per robot, the newest tick answered in each epoch."""

    def __init__(self, session, keys, ack: str, consumer: str):
        self.keys, self.consumer = keys, consumer
        self.cond = threading.Condition()
        self.done: dict[str, dict[int, int]] = {}
        self.inbox = bus.Inbox(name="replay.acks", on_message=self._on)
        self.sub = session.declare_subscriber(f"{keys.ns}/*/{ack}", self.inbox)
        self.live = bus.Liveliness(session, keys.alive_all())

    def _on(self, key: str, msg) -> None:
        robot, tick = getattr(msg, "robot", None), getattr(msg, "tick", None)
        epoch = getattr(msg, "epoch", 0)
        if not isinstance(robot, str) or not isinstance(tick, int):
            return
        with self.cond:
            per = self.done.setdefault(robot, {})
            per[epoch] = max(per.get(epoch, -1), tick)
            self.cond.notify_all()

    def consumers(self, robots) -> set[str]:
        """Those of ``robots`` whose consumer holds its token now."""
        names = self.live.names
        return {r for r in robots if f"{self.consumer}.{r}" in names}

    def wait(self, epoch: int, tick: int, robots: set[str], timeout: float, stop) -> bool:
        """Wait until each of ``robots`` with a live consumer answered ``tick`` of ``epoch``;
        False after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not stop.is_set():
                want = self.consumers(robots)
                if all(self.done.get(r, {}).get(epoch, -1) >= tick for r in want):
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(min(left, 0.05))
        return False

    def close(self) -> None:
        """Stop listening."""
        self.sub.undeclare()
        self.live.undeclare()


class Replayer:
    """Publishes one recording's chosen messages; ``run`` paces them (``speed``) or locks
    them to a consumer (``acks``)."""

    def __init__(self, session, keys, rec: Recording, patterns, skip, stop):
        self.session, self.keys, self.rec, self.stop = session, keys, rec, stop
        self.patterns, self.skip = patterns, skip
        self.pubs: dict[str, object] = {}
        self._chosen: dict[str, bool] = {}
        self.dropped: Counter = Counter()  # reason -> recorded payloads not published
        self.published = 0
        self.ticks = 0
        self.late = 0

    def put(self, m: Recorded) -> None:
        """Publish one message on its key under this namespace (the exact recorded bytes)."""
        pub = self.pubs.get(m.key)
        if pub is None:
            pub = self.pubs[m.key] = bus.publisher(self.session, f"{self.keys.ns}/{m.key}")
        pub.put(m.payload)
        self.published += 1

    def messages(self):
        """``(recorded, decoded)`` for the recording's published messages that ``--keys``
        chooses, in recorded order; a payload the codec refuses, or of another class than its
        channel's, is counted in ``dropped`` and skipped."""
        for m in self.rec.messages((PUB,)):
            ok = self._chosen.get(m.key)
            if ok is None:
                ok = self._chosen[m.key] = chosen(m.key, self.keys.ns, self.patterns, self.skip)
            if not ok:
                continue
            try:
                msg = decode(m.payload)
            except DecodeError as exc:
                self.dropped[reason(exc)] += 1
                continue
            if type(msg).__name__ != m.type:
                self.dropped["not its channel's message class"] += 1
                continue
            yield m, msg

    def run_timed(self, speed: float) -> None:
        """Each message at its recorded receive time (relative to the first), scaled by
        1/``speed``."""
        t0 = first = None
        for m, _msg in self.messages():
            if self.stop.is_set():
                return
            if first is None:
                t0, first = time.monotonic(), m.log_time
            due = t0 + (m.log_time - first) / 1e9 / speed
            if self.stop.wait(max(0.0, due - time.monotonic())):
                return
            self.put(m)

    def run_lockstep(self, acks: Acks, timeout: float) -> None:
        """Tick by tick: the next tick only once the consumers answered this one (module doc)."""
        current: tuple[int, int] | None = None
        robots: set[str] = set()
        for m, msg in self.messages():
            if self.stop.is_set():
                return
            stamp = tick_of(msg)
            if stamp is not None and (stamp[0], stamp[1]) != current:
                if current is not None:
                    self.settle(acks, current, robots, timeout)
                current, robots = (stamp[0], stamp[1]), set()
                self.ticks += 1
            if stamp is not None and stamp[2]:
                robots.add(stamp[2])
            self.put(m)
        if current is not None:
            self.settle(acks, current, robots, timeout)

    def settle(self, acks: Acks, current: tuple[int, int], robots: set[str], timeout: float):
        """Wait for the answers to tick ``current``; count it late if they did not come."""
        if not acks.wait(current[0], current[1], robots, timeout, self.stop):
            if not self.stop.is_set():
                self.late += 1
                if self.late <= 10 or self.late % 100 == 0:
                    log.warning(
                        "tick %d (epoch %d) not answered in %.1f s", *current[::-1], timeout
                    )


def serve_replies(session, keys, rec: Recording) -> list:
    """Queryables answering each recorded ``WorldInfo`` / ``RobotInfo`` key with its newest
    recorded reply, byte for byte."""
    newest: dict[str, bytes] = {}
    for m in rec.messages((REPLY,)):
        if m.type in SERVED_TYPES:
            newest[m.key] = m.payload
    served = []
    for rel, payload in newest.items():
        key = f"{keys.ns}/{rel}"

        def on_query(query, key=key, payload=payload):
            try:
                query.reply(key, payload)
            except Exception as exc:  # the requester went away
                log.debug("could not answer %s: %s", key, exc)

        served.append(session.declare_queryable(key, on_query))
    return served


def recorded_robots(rec: Recording) -> list[str]:
    """The robots whose simulator messages the recording holds (``<robot>/odom`` etc.)."""
    robots = {k.split("/")[0] for k, t in rec.topics.items() if t in SIM_TYPES - {"Clock"}}
    return sorted(robots)


def main(
    cfg: bus.BusConfig, rec: Recording, args: argparse.Namespace, stop, fallback: bool = False
) -> int:
    """Replay ``rec`` onto ``cfg``'s bus; 0 when every message went out (and, in lock-step,
    every tick was answered in time). ``fallback``: the credentials were found by default."""
    try:
        session = bus.open_operator(cfg, fallback)
    except bus.CredentialsError as exc:
        print(f"brooks replay: {exc}", file=sys.stderr)
        return 1
    if session is None:
        where = ", ".join(cfg.connect) or "(no endpoint)"
        print(f"brooks replay: no Zenoh router reachable at {where}", file=sys.stderr)
        return 1
    keys = cfg.keys
    patterns = parse_keys(args.keys, cfg.namespace)
    skip = [consumer_keys(cfg.namespace, args.ack)] if args.lockstep else []
    t0 = time.monotonic()
    with session:
        served = [] if args.no_serve else serve_replies(session, keys, rec)
        player = Replayer(session, keys, rec, patterns, skip, stop)
        acks = Acks(session, keys, args.ack, args.consumer) if args.lockstep else None
        try:
            with node.tokens(session, keys.alive(TOKEN)):
                if acks is not None:
                    robots = recorded_robots(rec)
                    if not wait_consumers(acks, robots, args.wait, stop):
                        missing = sorted(set(robots) - acks.consumers(robots))
                        tokens = ", ".join(keys.alive(f"{args.consumer}.{r}") for r in missing)
                        print(
                            f"brooks replay: --lockstep: no consumer after {args.wait:g} s "
                            f"({tokens} not live; start one, or choose --consumer/--ack)",
                            file=sys.stderr,
                        )
                        return 1
                    player.run_lockstep(acks, args.lockstep_timeout)
                else:
                    player.run_timed(args.speed)
        except RecordingError as exc:
            print(f"brooks replay: {exc}", file=sys.stderr)
            return 1
        finally:
            if acks is not None:
                acks.close()
            for q in served:
                q.undeclare()
    wall = time.monotonic() - t0
    ticks = f", {player.ticks} ticks, {player.late} late" if args.lockstep else ""
    dropped = sum(player.dropped.values())
    why = ", ".join(f"{k} {v}" for k, v in sorted(player.dropped.items()))
    print(
        f"brooks replay: published {player.published:,} messages{ticks} in {wall:.1f} s, "
        f"{dropped} dropped" + (f" ({why})" if why else ""),
        file=sys.stderr,
    )
    if stop.is_set():
        return 130
    return 1 if player.late else 0


def wait_consumers(acks: Acks, robots: list[str], timeout: float, stop) -> bool:
    """Wait until every robot's consumer token is live; False after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not stop.is_set():
        if acks.consumers(robots) == set(robots):
            return True
        if time.monotonic() >= deadline:
            return False
        stop.wait(0.05)
    return False


def cli(argv: list[str]) -> int:
    """``brooks replay``: flags and file checked (exit 2 / 1), then the replay."""
    parser = node.parser("brooks replay", __doc__.split("\n\n")[0], "sim")
    parser.add_argument("file", metavar="FILE.mcap", help="a recording (brooks record)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument(
        "--speed",
        type=node.positive(float),
        default=1.0,
        help="real-time factor over the recorded times (default 1)",
    )
    pace.add_argument(
        "--lockstep", action="store_true", help="wait for the consumer's answer to each tick"
    )
    parser.add_argument(
        "--keys",
        default="**",
        metavar="PATTERN",
        help="comma-separated key expressions to replay, under the namespace (default **)",
    )
    parser.add_argument(
        "--ack",
        default="map/pose",
        help="lock-step: the key (under <ns>/<robot>/) on which the consumer answers each tick "
        "(default map/pose); the keys in its folder (map/**) are not replayed",
    )
    parser.add_argument(
        "--consumer",
        default="mapper",
        help="lock-step: the consumer's token name before "
        ".<robot> (default mapper: <ns>/alive/mapper.r0)",
    )
    parser.add_argument(
        "--lockstep-timeout",
        type=node.positive(float),
        default=2.0,
        metavar="S",
        help="lock-step: s to wait for one tick's answers (default 2)",
    )
    parser.add_argument(
        "--wait",
        type=node.positive(float),
        default=30.0,
        metavar="S",
        help="lock-step: s to wait for the consumers to be live (default 30)",
    )
    parser.add_argument(
        "--no-serve",
        action="store_true",
        help="do not serve the recorded world and robot info (a live simulator does)",
    )
    args = parser.parse_args(argv)
    cfg = bus.bus_from_args(args, parser)
    try:
        parse_keys(args.keys, cfg.namespace)
        zenoh.KeyExpr(f"{cfg.namespace}/*/{args.ack}")
        zenoh.KeyExpr(consumer_keys(cfg.namespace, args.ack))
    except ValueError as exc:
        parser.error(str(exc))
    except zenoh.ZError as exc:
        parser.error(f"--ack {args.ack!r}: not a key expression ({clip(exc, 80)})")
    try:
        rec = open_recording(args.file)
    except RecordingError as exc:
        if "no such file" in str(exc):
            parser.error(str(exc))
        print(f"brooks replay: {exc}", file=sys.stderr)
        return 1
    cfg.connect_timeout = CONNECT_TIMEOUT_S
    fallback = bus.default_credentials(cfg, "sim")
    return node.run(args, main, cfg, rec, args, fallback=fallback)


if __name__ == "__main__":
    sys.exit(cli(sys.argv[1:]))
