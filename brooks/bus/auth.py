"""A stack's credentials and access control: Zenoh's own user/password authentication and ACL.

A credentials folder holds one ``<role>.secret`` file per role (``user:password``, the user is
the role's name) and the router's dictionary ``users.txt``; every file is readable only by its
owner. A router given the folder admits only those users and applies ``acl(namespace)``: each
role may put, serve and query only what its part of the protocol needs (docs/deployment.md).
A process given the folder logs in as its role. Nothing here opens a session.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

from brooks.keys import is_chunk

ROLES = ("sim", "behaviour", "arbiter", "mapper", "viewer", "operator", "supervisor")
"""Who may do what on the bus (``acl``). The supervisor is a seventh role: it serves its host's
``<ns>/supervisor/<host>``, publishes its table and resumes a lock-step simulator."""
SECRET_SUFFIX = ".secret"
DICTIONARY = "users.txt"
"""The router's user/password dictionary, one ``user:password`` line per role."""
ENV = "BROOKS_CREDENTIALS"
"""Environment variable naming the credentials folder (``default_dir``)."""


class CredentialsError(Exception):
    """A credentials folder or file is missing, unreadable, malformed or too open."""


def default_dir(namespace: str) -> Path:
    """``$BROOKS_CREDENTIALS``, else ``~/.config/brooks/credentials/<namespace>`` (``/`` in
    the namespace becomes ``_``): where ``brooks up`` keeps a stack's credentials and where
    ``brooks ps`` and the other commands look for the operator's."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).expanduser()
    base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / "brooks" / "credentials" / namespace.replace("/", "_")


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to a new file readable and writable only by its owner (mode 0600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def behaviour_role(name: str) -> str:
    """The user a behaviour named ``name`` logs in as: ``behaviour.<name>``, which may put only
    its own desire key and hold only its own token (``acl``)."""
    return f"behaviour.{name}"


def is_role(role: str) -> bool:
    """One of ``ROLES``, or ``behaviour.<name>`` with ``name`` a key chunk."""
    prefix, dot, name = role.partition(".")
    return role in ROLES or (prefix == "behaviour" and bool(dot) and is_chunk(name))


def behaviour_names(folder: str | Path) -> list[str]:
    """The behaviours that have their own secret in ``folder`` (``behaviour.<name>.secret``)."""
    found = Path(folder).expanduser().glob(f"behaviour.*{SECRET_SUFFIX}")
    names = (p.name[len("behaviour.") : -len(SECRET_SUFFIX)] for p in found)
    return sorted(n for n in names if is_chunk(n))


def create(folder: str | Path, behaviours=()) -> Path:
    """Make ``folder`` (mode 0700) with a fresh random password for every role, and for every
    behaviour name in ``behaviours``, that has none yet, and the router's dictionary; existing
    secrets are kept, so every host that shares the folder shares the stack's credentials.
    Returns the folder."""
    folder = Path(folder).expanduser()
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    for name in behaviours:
        if not is_chunk(name):
            raise CredentialsError(f"behaviour name {name[:40]!r} is not a key chunk")
    for role in [*ROLES, *(behaviour_role(n) for n in behaviours)]:
        path = folder / f"{role}{SECRET_SUFFIX}"
        if not path.exists():
            _write_private(path, f"{role}:{secrets.token_urlsafe(24)}\n")
    dictionary = folder / DICTIONARY
    roles = [*ROLES, *(behaviour_role(n) for n in behaviour_names(folder))]
    lines = "".join(f"{u}:{p}\n" for u, p in (secret(folder, r) for r in roles))
    if not dictionary.exists() or dictionary.read_text() != lines:
        dictionary.unlink(missing_ok=True)
        _write_private(dictionary, lines)
    return folder


def secret(folder: str | Path, role: str) -> tuple[str, str]:
    """``(user, password)`` of ``role`` from ``folder/<role>.secret``; CredentialsError with
    the file and the reason when it is missing, malformed or readable by others."""
    if not is_role(role):
        raise CredentialsError(
            f"unknown role {role[:40]!r}; roles: {', '.join(ROLES)}, behaviour.NAME"
        )
    path = Path(folder).expanduser() / f"{role}{SECRET_SUFFIX}"
    try:
        mode = path.stat().st_mode
        text = path.read_text().strip()
    except OSError as exc:
        raise CredentialsError(
            f"{path}: cannot read the {role} credentials ({exc.strerror})"
        ) from None
    if mode & 0o077:
        raise CredentialsError(f"{path}: readable by others (mode {mode & 0o777:o}); chmod 600 it")
    user, sep, password = text.partition(":")
    if not sep or user != role or not password or "\n" in password:
        raise CredentialsError(f"{path}: expected one line 'ROLE:PASSWORD' for role {role!r}")
    return user, password


def has_secret(folder: str | Path | None, role: str) -> bool:
    """Is there a ``role`` secret file in ``folder``?"""
    return folder is not None and (Path(folder).expanduser() / f"{role}{SECRET_SUFFIX}").exists()


def _rule(rule_id: str, messages: list[str], keys: list[str], flows=("ingress",)) -> dict:
    return {
        "id": rule_id,
        "messages": messages,
        "flows": list(flows),
        "permission": "allow",
        "key_exprs": keys,
    }


def acl(namespace: str, behaviours=()) -> dict:
    """The router's ``access_control`` section for a stack on ``namespace``: default deny.

    Everyone logged in reads (subscribes to) the namespace, holds its process token
    (``<ns>/alive/NAME``) and asks the read-only queryables (world, robot info, map snapshot).
    Writes are per role: the sim puts sensor data and the clock, a behaviour only desires (and
    holds ``<ns>/ROBOT/alive/behaviour/NAME``), the arbiter only commands and its status (and
    holds ``<ns>/ROBOT/alive/controller/NAME``), the mapper only map topics, the supervisor
    only its table; only the operator and the supervisor query ``sim/control``, only the
    operator the supervisors. Each of ``behaviours`` logs in as ``behaviour.<name>`` and may
    put only ``*/desire/<name>`` and hold only ``*/alive/behaviour/<name>``, so one behaviour
    cannot speak for another; the shared ``behaviour`` role may do neither."""
    n = namespace
    put, serve, ask = ["put"], ["declare_queryable", "reply"], ["query"]
    rules = [
        _rule(
            "read",
            ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            [f"{n}/**"],
        ),
        _rule("alive", ["liveliness_token"], [f"{n}/alive/*"]),
        # a robot's behaviour and controller tokens gate its lock-step ticks: a stray behaviour
        # token makes the arbiter wait its deadline (1 s) every tick, a stray controller token
        # makes the sim wait for commands of a robot no arbiter drives
        _rule("controller_alive", ["liveliness_token"], [f"{n}/*/alive/controller/*"]),
        _rule("ask_reads", ask, [f"{n}/world", f"{n}/*/info", f"{n}/*/map/snapshot"]),
        _rule(  # egress declarations: a publisher sends only once told a subscriber matches
            "receive",
            [
                "put",
                "delete",
                "query",
                "reply",
                "liveliness_token",
                "declare_subscriber",
                "declare_queryable",
            ],
            [f"{n}/**"],
            flows=("egress",),
        ),
        _rule("sim_put", put, [f"{n}/*/sonar", f"{n}/*/odom", f"{n}/*/truth", f"{n}/clock"]),
        _rule("sim_serve", serve, [f"{n}/sim/control", f"{n}/world", f"{n}/*/info"]),
        _rule("arbiter_put", put, [f"{n}/*/cmd", f"{n}/*/arbiter/status"]),
        _rule("mapper_put", put, [f"{n}/*/map/pose", f"{n}/*/map/points", f"{n}/*/map/lines"]),
        _rule("mapper_serve", serve, [f"{n}/*/map/snapshot"]),
        _rule("supervisor_put", put, [f"{n}/services/*"]),
        _rule("supervisor_serve", serve, [f"{n}/supervisor/*"]),
        _rule("control", ask, [f"{n}/sim/control"]),
        _rule("supervise", ask, [f"{n}/supervisor/*"]),
    ]
    grants = {
        "sim": ["sim_put", "sim_serve"],
        "arbiter": ["arbiter_put", "controller_alive"],
        "mapper": ["mapper_put", "mapper_serve"],
        "viewer": [],
        "operator": ["control", "supervise"],
        "supervisor": ["supervisor_put", "supervisor_serve", "control"],
    }
    users = [behaviour_role(b) for b in behaviours]
    for b in behaviours:  # one behaviour's own desire key and token
        rules.append(_rule(f"desire.{b}", put, [f"{n}/*/desire/{b}"]))
        rules.append(_rule(f"token.{b}", ["liveliness_token"], [f"{n}/*/alive/behaviour/{b}"]))
        grants[behaviour_role(b)] = [f"desire.{b}", f"token.{b}"]
    subjects = [{"id": "everyone", "usernames": [*ROLES, *users]}]
    subjects += [{"id": role, "usernames": [role]} for role in [*ROLES, *users]]
    policies = [{"rules": ["read", "alive", "ask_reads", "receive"], "subjects": ["everyone"]}]
    policies += [{"rules": r, "subjects": [role]} for role, r in grants.items() if r]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def router_settings(folder: str | Path, namespace: str) -> dict[str, str]:
    """Zenoh config entries (key -> JSON5) that lock a router: the dictionary, the ACL."""
    dictionary = Path(folder).expanduser().resolve() / DICTIONARY
    if not dictionary.exists():
        raise CredentialsError(f"{dictionary}: no router dictionary (brooks credentials create)")
    return {
        "transport/auth/usrpwd/dictionary_file": json.dumps(str(dictionary)),
        "access_control": json.dumps(acl(namespace, behaviour_names(folder))),
    }


def client_settings(folder: str | Path, role: str) -> dict[str, str]:
    """Zenoh config entries (key -> JSON5) that log a client in as ``role``."""
    user, password = secret(folder, role)
    return {
        "transport/auth/usrpwd/user": json.dumps(user),
        "transport/auth/usrpwd/password": json.dumps(password),
    }
