"""``brooks fleet behaviour|arbiter|mapper ...``: one role for many robots in one process.

Each role's fleet module lives beside its one-robot service (``services/*/fleet.py``);
``brooks up --layout fleet`` starts one of each per role (docs/architecture.md, "Fleet mode").
"""

from __future__ import annotations

import importlib
import sys

ROLES = {
    "behaviour": "brooks.services.behaviours.fleet",
    "arbiter": "brooks.services.arbiter.fleet",
    "mapper": "brooks.services.mapper.fleet",
}
"""Role -> the module whose ``cli(argv)`` runs it."""


def cli(argv: list[str]) -> int:
    """Dispatch to the role's ``cli``; no role or an unknown one exits 2 with the usage."""
    if not argv or argv[0] not in ROLES:
        got = f"unknown role {argv[0]!r}; " if argv and argv[0] not in ("-h", "--help") else ""
        print(
            f"usage: brooks fleet {{{','.join(ROLES)}}} ARGS ({got}see --help of each)",
            file=sys.stderr,
        )
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    return int(importlib.import_module(ROLES[argv[0]]).cli(argv[1:]) or 0)
