"""The simulator service: runs a ``Simulator`` on the bus (docs/protocol.md, docs/simulator.md).

Per tick and robot it publishes ``odom``, ``sonar`` and ``truth``, then one ``clock``. It serves
``<ns>/<robot>/info``, ``<ns>/world`` and ``<ns>/sim/control``, takes commands from
``<ns>/<robot>/cmd`` through an Inbox, and holds ``<ns>/alive/sim``. Real time paces ticks to
absolute wall-clock deadlines of ``dt / speed`` s and applies the newest command; lock-step starts
paused and steps when every robot with a live controller has answered the tick, or on timeout.

A command counts only when it answers the current run: its ``epoch`` is the simulator's, and its
tick is the current one (lock-step) or one of the last 5 (real time: the watchdog). Others
are counted as ``stale`` and dropped, so nothing sent before a reset (or forged) moves a robot.
Nothing from the bus may stop the loop: control requests are read size-limited and answered with
clipped text, and a message that fails to publish is counted and logged, not raised.
"""

from __future__ import annotations

import logging
import threading
import time

from brooks.services.sim.options import SimOptions, parser
from brooks.services.sim.simulator import Simulator, TeleportError

from brooks import bus, node
from brooks.codec import DecodeError
from brooks.logs import clip
from brooks.mapfile import MapError, load_map
from brooks.messages import Clock, Command, Reply, SimControl

log = logging.getLogger("brooks.sim")

POLL = 0.005
"""s: longest wait between looks at the control queue and the stop event."""

LOG_FIRST = 10
"""Each kind of dropped input is logged for its first ten, then every hundredth."""


def _log_some(count: int, text: str, *args) -> None:
    """Log a warning for the first ``LOG_FIRST`` counts, then every hundredth."""
    if count <= LOG_FIRST or count % 100 == 0:
        log.warning(text, *args)


class SimNode:
    """The bus side of one simulator run: publishers, command intake, control requests."""

    def __init__(self, session, keys, sim: Simulator, options: SimOptions):
        self.session, self.keys, self.sim, self.options = session, keys, sim, options
        self.lockstep = options.mode == "lockstep"
        self.paused = self.lockstep
        self.pause_at = options.pause_at
        self.need_publish = True
        self.finished = False  # lock-step: the last tick is out
        self.waited_since = 0.0  # s monotonic: when the current lock-step tick was published
        self.lock = threading.Lock()  # lock-step: the main thread and command callbacks
        self.pending: dict[str, Command] = {}
        self.mismatched = 0  # commands whose robot field differs from their key
        self.ignored = 0  # commands for robots that do not exist
        self.stale = 0  # commands of another epoch, or for a tick not being answered now
        self.publish_errors = 0  # messages that could not be built or sent
        self.watchdog_stops = 0  # times the watchdog stopped a robot that had been commanded
        self.bad_requests = 0  # control requests that did not decode or failed
        self.pubs = {
            r: tuple(bus.publisher(session, k(r)) for k in (keys.odom, keys.sonar, keys.truth))
            for r in sim.names
        }
        self.clock_pub = bus.publisher(session, keys.clock())
        on_command = self.on_command if self.lockstep else None
        self.inbox = bus.Inbox(Command, name="sim.cmd", on_message=on_command)
        self.cmd_sub = session.declare_subscriber(f"{keys.ns}/*/cmd", self.inbox)
        self.control = session.declare_queryable(keys.sim_control())
        self.info = [
            bus.serve(session, keys.robot_info(r), self._info_handler(r), name=f"info {r}")
            for r in sim.names
        ]
        world = sim.world_info(options.mode)
        self.world = bus.serve(session, keys.world(), lambda _req: world, name="world")
        self.controllers = (
            {r: bus.Liveliness(session, keys.alive_controllers(r)) for r in sim.names}
            if self.lockstep
            else {}
        )

    def _info_handler(self, robot: str):
        info = self.sim.robot_info(robot)
        return lambda _req: info

    # --- publishing --------------------------------------------------------------------------
    def publish(self) -> None:
        """This tick's odom, sonar, truth for every robot, then the clock. A robot whose
        messages fail is counted and logged; the others and the clock still go out."""
        sim = self.sim
        for r, (p_odom, p_sonar, p_truth) in self.pubs.items():
            try:
                bus.put(p_odom, sim.odom(r))
                bus.put(p_sonar, sim.sonar(r))
                bus.put(p_truth, sim.truth(r))
            except Exception as exc:  # a bad value or a bus error must not stop the loop
                self._publish_failed(f"{r} tick {sim.tick}", exc)
        if self.pause_at and sim.tick >= self.pause_at:
            self.paused = True  # before the clock, which reports it
            self.pause_at = 0  # once: a later resume runs on
        self.publish_clock()

    def publish_clock(self) -> None:
        """This tick's ``Clock`` (mode, speed, paused, epoch); a failure is counted, not raised."""
        speed = 0.0 if self.lockstep else self.options.speed
        try:
            bus.put(
                self.clock_pub,
                Clock(
                    tick=self.sim.tick,
                    t=self.sim.t,
                    mode=self.options.mode,
                    speed=speed,
                    paused=self.paused,
                    epoch=self.sim.epoch,
                ),
            )
        except Exception as exc:
            self._publish_failed(f"clock tick {self.sim.tick}", exc)

    def _publish_failed(self, what: str, exc: Exception) -> None:
        self.publish_errors += 1
        _log_some(
            self.publish_errors,
            "publish of %s failed (#%d): %s",
            what,
            self.publish_errors,
            clip(exc),
        )

    # --- commands ----------------------------------------------------------------------------
    def take(self, item) -> None:
        """File one ``(key, Command)`` from the inbox: newest per robot of the current epoch
        (lock-step: this tick's; real time: no older than the watchdog, none ahead)."""
        key, cmd = item
        robot = key.rsplit("/", 2)[-2]
        if robot not in self.sim.robots:
            self.ignored += 1
            _log_some(self.ignored, "command on %s: no such robot: ignored", clip(key))
            return
        if cmd.robot != robot:
            self.mismatched += 1
            _log_some(self.mismatched, "command on %s names robot %r: rejected", key, cmd.robot)
            return
        if not self.current(cmd):
            self.stale += 1
            _log_some(
                self.stale,
                "stale command on %s (#%d): epoch %d tick %d, current epoch %d tick %d",
                key,
                self.stale,
                cmd.epoch,
                cmd.tick,
                self.sim.epoch,
                self.sim.tick,
            )
            return
        self.pending[robot] = cmd

    def current(self, cmd: Command) -> bool:
        """Does ``cmd`` answer the run and tick being simulated now?"""
        tick = self.sim.tick
        if cmd.epoch != self.sim.epoch:
            return False
        if self.lockstep:
            return cmd.tick == tick
        # real time: no older than the watchdog, since a command that old is stale on arrival
        late = round(self.sim.config.watchdog / self.sim.config.dt)
        return tick - late <= cmd.tick <= tick

    def on_command(self, key: str, cmd: Command) -> None:
        """Lock-step, on Zenoh's thread: file the command and step once the tick is answered,
        so the next sonar leaves without waking the main thread."""
        with self.lock:
            self.take((key, cmd))
            if not (self.paused or self.need_publish or self.finished) and self.answered():
                self.advance()

    def step(self) -> None:
        """Step on the pending commands, then log what the watchdog did (the user is told when
        a robot stops for want of commands, and when commands move it again)."""
        self.sim.step(self.pending)
        self.pending.clear()
        for robot, held, tick in self.sim.watchdog_events:
            if held:
                self.watchdog_stops += 1
                log.warning(
                    "%s: no command for %.1f s: the watchdog stops the robot (step from tick %d)",
                    robot,
                    self.sim.config.watchdog,
                    tick,
                )
            else:
                log.info("%s: under command (step from tick %d)", robot, tick)
        self.sim.watchdog_events.clear()

    def advance(self) -> None:
        """Lock-step (lock held): step on this tick's commands, publish the next tick."""
        self.step()
        self.publish()
        self.waited_since = time.monotonic()
        self.finished = _done(self)

    def answered(self) -> bool:
        """Lock-step: has every robot with a live controller sent this tick's command?"""
        return all(r in self.pending for r, live in self.controllers.items() if live.names)

    @property
    def rejected(self) -> int:
        """Commands refused as malformed: undecodable, on another robot's key, unusable."""
        return self.inbox.rejected + self.mismatched + self.sim.rejected

    # --- control -----------------------------------------------------------------------------
    def serve_control(self) -> None:
        """Answer every queued control request (runs on the service thread, not Zenoh's).
        Each is read size-limited and answered with clipped text; none can raise out of here."""
        while (query := self.control.try_recv()) is not None:
            try:
                reply = self.handle(bus.read_request(query, SimControl))
            except DecodeError as exc:
                self.bad_requests += 1
                _log_some(self.bad_requests, "bad control request: %s", clip(exc))
                reply = Reply(ok=False, message=f"bad request: {clip(exc)}")
            except Exception as exc:  # a bad request must never kill the simulator
                self.bad_requests += 1
                log.exception("control request failed")
                reply = Reply(ok=False, message=f"error: {clip(exc)}")
            bus.answer(query, reply)
            try:
                query.drop()
            except Exception as exc:  # already gone
                log.debug("query drop: %s", clip(exc))

    def handle(self, req: SimControl) -> Reply:
        """pause, resume, reset, teleport or status."""
        if req.op == "pause":
            self.paused = True
            self.publish_clock()
        elif req.op == "resume":
            self.paused = False
            self.waited_since = time.monotonic()  # lock-step: the wait for this tick starts now
            self.publish_clock()
        elif req.op == "reset":
            self.reset()
        elif req.op == "teleport":
            try:
                self.sim.teleport(req.robot, req.x, req.y, req.theta)
            except TeleportError as exc:
                return Reply(ok=False, message=clip(exc))
        elif req.op != "status":
            return Reply(ok=False, message=f"unknown op {clip(repr(req.op), 80)}")
        return Reply(ok=True, message=self.status())

    def reset(self) -> None:
        """A new run: tick 0 of a new epoch, every pending and per-robot command dropped (the
        robots are rebuilt), tick 0 published at once, paused or not. Commands still queued
        for the old run carry its epoch and are dropped as stale when taken."""
        old, tick = self.sim.epoch, self.sim.tick
        self.sim.reset()
        self.pending.clear()
        self.finished = False
        if self.lockstep:  # (lock held) out now, paused or not: controllers answer at once
            self.publish()
            self.need_publish = False
            self.waited_since = time.monotonic()
        else:  # the loop publishes it next, paused or not, and re-bases its deadline
            self.need_publish = True
        log.info("sim: reset at tick %d: epoch %d -> %d", tick, old, self.sim.epoch)

    def status(self) -> str:
        """One line of ``key=value`` counters: tick, time, epoch, mode, refusals, errors."""
        return (
            f"tick={self.sim.tick} t={self.sim.t:.3f} epoch={self.sim.epoch} "
            f"mode={self.options.mode} paused={self.paused} robots={len(self.sim.names)} "
            f"rejected={self.rejected} ignored={self.ignored} stale={self.stale} "
            f"bad_requests={self.bad_requests} publish_errors={self.publish_errors} "
            f"watchdog_stops={self.watchdog_stops}"
        )

    def close(self) -> None:
        """Stop tracking the controllers' liveliness (the session closes the rest)."""
        for live in self.controllers.values():
            live.undeclare()


def main(bus_cfg: bus.BusConfig, options: SimOptions, stop: threading.Event | None = None) -> int:
    """Run the simulator until ``stop`` is set or ``options.ticks`` ticks have passed."""
    stop = stop or threading.Event()
    sim = Simulator(load_map(options.map), options.sim_config())
    with (
        bus.open_session(bus_cfg) as session,
        node.tokens(session, bus_cfg.keys.alive("sim")),
    ):
        svc = SimNode(session, bus_cfg.keys, sim, options)
        log.info(
            "sim: map %s, %d x %s, %s, seed %d",
            sim.world.name,
            len(sim.names),
            options.model,
            options.mode,
            options.seed,
        )
        try:
            (_run_lockstep if svc.lockstep else _run_realtime)(svc, stop)
        finally:
            log.info(
                "sim: stopped at tick %d; rejected commands %d (undecodable %d, wrong "
                "robot %d), ignored (unknown robot) %d, stale %d; bad control requests %d, "
                "publish errors %d",
                sim.tick,
                svc.rejected,
                svc.inbox.rejected,
                svc.mismatched,
                svc.ignored,
                svc.stale,
                svc.bad_requests,
                svc.publish_errors,
            )
            svc.close()
    return 0


def _done(svc: SimNode) -> bool:
    """Has the run reached ``--ticks`` (never, when it is 0)?"""
    return svc.options.ticks > 0 and svc.sim.tick >= svc.options.ticks


def _run_realtime(svc: SimNode, stop: threading.Event) -> None:
    """Ticks on absolute deadlines ``dt / speed`` apart; the newest command wins."""
    period = svc.options.dt / svc.options.speed
    deadline = time.monotonic()
    while not stop.is_set():
        svc.serve_control()
        if svc.need_publish:
            svc.publish()
            svc.need_publish = False
            deadline = time.monotonic() + period
        if _done(svc):
            return
        if svc.paused:
            stop.wait(POLL)
            deadline = time.monotonic() + period
            continue
        now = time.monotonic()
        if now < deadline:
            stop.wait(min(POLL, deadline - now))
            continue
        for item in svc.inbox.drain():
            svc.take(item)
        svc.step()
        svc.need_publish = True
        deadline += period
        if time.monotonic() - deadline > period:  # fell behind: do not burst to catch up
            deadline = time.monotonic()


def _run_lockstep(svc: SimNode, stop: threading.Event) -> None:
    """Paused until resume; then each tick steps once every live controller has answered
    (``SimNode.on_command``) or, here, when ``lockstep_timeout`` s pass without that."""
    timeout = svc.options.lockstep_timeout
    while not stop.is_set():
        with svc.lock:
            svc.serve_control()
            if svc.finished:
                return
            if not svc.paused:
                if svc.need_publish:
                    if _done(svc):
                        svc.publish()
                        return
                    svc.pending.clear()
                    svc.publish()
                    svc.need_publish = False
                    svc.waited_since = time.monotonic()
                late = time.monotonic() - svc.waited_since > timeout
                if not svc.paused and (svc.answered() or late):
                    if not svc.answered():
                        log.debug("tick %d: lock-step timeout", svc.sim.tick)
                    svc.advance()
                    continue  # no controller: run on at full speed
        stop.wait(POLL)


def cli(argv: list[str]) -> int:
    """``brooks sim [flags]`` (docs/simulator.md); bad flags, a bad map or a robot count that
    does not fit exit 2 before anything joins the bus."""
    p = parser()
    args = p.parse_args(argv)
    bus_cfg = bus.bus_from_args(args, p)
    fields = {k: v for k, v in vars(args).items() if k in SimOptions.__annotations__}
    options = SimOptions(**fields)
    try:
        Simulator(load_map(options.map), options.sim_config())
    except (MapError, ValueError) as exc:
        p.error(str(exc))
    return node.run(args, main, bus_cfg, options)
