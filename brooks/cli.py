"""The ``brooks`` command: one subcommand per service or tool, each dispatched lazily.

Each target is ``module:function`` taking the remaining argv and returning an exit code; argument
parsing lives there, beside the service's ``main(config, ...)``.
"""

from __future__ import annotations

import importlib
import os
import sys

COMMANDS = {
    "up": ("brooks.launch.up:cli", "run the whole stack with the dashboard"),
    "run": (
        "brooks.launch.run:cli",
        "run the stack headless for N ticks, write metrics",
    ),
    "report": ("brooks.launch.report:cli", "re-run the seed's experiments, write experiments.md"),
    "sim": ("brooks.services.sim.service:cli", "the simulator service"),
    "behaviour": ("brooks.services.behaviours.runner:cli", "run one behaviour as a service"),
    "arbiter": ("brooks.services.arbiter.service:cli", "the arbiter service"),
    "mapper": ("brooks.services.mapper.service:cli", "the mapper service"),
    "fleet": ("brooks.launch.fleet:cli", "behaviour, arbiter or mapper for many robots at once"),
    "viewer": ("brooks.viewer.app:cli", "the web dashboard"),
    "foxglove": ("brooks.services.foxglove.service:cli", "bridge a running stack to Foxglove"),
    "map": ("brooks.services.mapper.mapcli:cli", "inspect, convert and render .map files"),
    "ps": ("brooks.launch.ctl:cli_ps", "list the supervisor's services"),
    "kill": ("brooks.launch.ctl:cli_kill", "stop a service"),
    "start": ("brooks.launch.ctl:cli_start", "start a service"),
    "restart": ("brooks.launch.ctl:cli_restart", "restart a service"),
    "swap": ("brooks.launch.ctl:cli_swap", "replace a running behaviour by another"),
    "down": ("brooks.launch.ctl:cli_down", "stop the whole stack"),
    "record": ("brooks.launch.record:cli", "record a running stack to an MCAP file"),
    "replay": ("brooks.launch.replay:cli", "publish an MCAP recording back onto the bus"),
    "credentials": ("brooks.launch.router:cli_credentials", "make a stack's credentials folder"),
    "router-config": ("brooks.launch.router:cli_router_config", "print a zenohd config"),
}


def usage() -> str:
    """The command list ``brooks --help`` prints."""
    rows = "\n".join(f"  {name:<14} {help_}" for name, (_, help_) in COMMANDS.items())
    return f"usage: brooks COMMAND [ARGS...]\n\ncommands:\n{rows}\n"


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``brooks COMMAND ARGS...`` to the command's ``cli``; its exit code (2: unknown
    command, 130: interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage(), end="")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"brooks: unknown command {name!r}\n\n{usage()}", file=sys.stderr, end="")
        return 2
    module, func = COMMANDS[name][0].split(":")
    try:
        return int(getattr(importlib.import_module(module), func)(rest) or 0)
    except KeyboardInterrupt:  # Ctrl-C before a command set its own handler: no traceback
        print(f"brooks {name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `brooks ps | head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
