"""Deployment helpers: ``brooks credentials`` (make a stack's secrets), ``brooks router-config``
(a zenohd config for the stack: listen endpoints, lease, limits, credentials and ACL, TLS) and
``find_zenohd`` (the router binary ``scripts/install-zenohd.sh`` builds).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from brooks import bus
from brooks.behaviour import registered
from brooks.keys import DEFAULT_NAMESPACE, check_namespace

ZENOHD_VERSION = "1.10.2"
"""The router's version: the eclipse-zenoh wheel's line (pyproject pins 1.10.x)."""


def find_zenohd() -> str | None:
    """Path of a zenohd binary: ``$BROOKS_ZENOHD``, the install script's cache
    (``$BROOKS_ZENOHD_ROOT`` or ``~/.cache/brooks/zenohd-VERSION``), else ``PATH``; None when
    there is none."""
    if os.environ.get("BROOKS_ZENOHD"):
        return os.environ["BROOKS_ZENOHD"]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    root = Path(
        os.environ.get("BROOKS_ZENOHD_ROOT") or cache / "brooks" / f"zenohd-{ZENOHD_VERSION}"
    )
    if (root / "bin" / "zenohd").is_file():
        return str(root / "bin" / "zenohd")
    return shutil.which("zenohd")


def router_config(
    listen: list[str],
    namespace: str = DEFAULT_NAMESPACE,
    credentials: str | None = None,
    tls: dict[str, str] | None = None,
) -> dict:
    """A zenohd configuration (as a dict, written as JSON, which JSON5 reads) for one stack:
    ``listen`` endpoints, multicast off, Brooks' lease and limits; locked with
    ``credentials`` (the dictionary and the ACL of ``namespace``); ``tls``: the
    ``transport/link/tls`` entries (``listen_certificate``, ``listen_private_key``, ...)."""
    conf: dict = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}},
    }
    # the same lease and limits every Brooks process gets (brooks.bus.config), and the lock
    settings = {"transport/link/tx/lease": str(bus.LEASE_MS), **bus.LIMITS}
    if credentials:
        settings.update(bus.auth.router_settings(credentials, namespace))
    for key, value in settings.items():
        _nest(conf, key, json.loads(value))
    if tls:
        conf["transport"]["link"]["tls"] = dict(tls)
    return conf


def _nest(conf: dict, key: str, value) -> None:
    """Set ``conf[a][b][c] = value`` for the Zenoh config path ``key`` = ``a/b/c``."""
    *parents, last = key.split("/")
    for part in parents:
        conf = conf.setdefault(part, {})
    conf[last] = value


def cli_credentials(argv: list[str]) -> int:
    """``brooks credentials [DIR]``: make (or complete) a stack's credentials folder."""
    p = argparse.ArgumentParser(
        prog="brooks credentials",
        description="Make a stack's credentials folder: one secret per role and per registered "
        "behaviour, and the router's dictionary, each readable only by its owner. Existing "
        "secrets are kept.",
    )
    p.add_argument("dir", nargs="?", default=None, help="folder (default: brooks up's)")
    p.add_argument("--namespace", default=DEFAULT_NAMESPACE)
    args = p.parse_args(argv)
    folder = args.dir or str(bus.auth.default_dir(args.namespace))
    try:
        made = bus.auth.create(folder, registered())
    except OSError as exc:
        print(f"brooks credentials: {folder}: {exc.strerror}", file=sys.stderr)
        return 1
    print(made)
    return 0


def cli_router_config(argv: list[str]) -> int:
    """``brooks router-config``: print a zenohd config for a stack (``zenohd -c FILE``)."""
    p = argparse.ArgumentParser(
        prog="brooks router-config",
        description="Print a zenohd configuration for one Brooks stack: its endpoints, lease "
        "and limits, and (unless --insecure) its credentials and access control.",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"default tcp/0.0.0.0:{bus.DEFAULT_PORT}",
    )
    p.add_argument("--namespace", default=DEFAULT_NAMESPACE)
    p.add_argument("--credentials", default=None, metavar="DIR", help="the stack's folder")
    p.add_argument("--insecure", action="store_true", help="no authentication, no ACL")
    p.add_argument("--tls-certificate", default=None, metavar="PEM")
    p.add_argument("--tls-key", default=None, metavar="PEM")
    p.add_argument("--tls-root-ca", default=None, metavar="PEM", help="CA for client certificates")
    args = p.parse_args(argv)
    try:
        check_namespace(args.namespace)
    except ValueError as exc:
        p.error(str(exc))
    if args.insecure and args.credentials:
        p.error("give --credentials or --insecure, not both")
    if bool(args.tls_certificate) != bool(args.tls_key):
        p.error("--tls-certificate and --tls-key go together")
    credentials = None
    if not args.insecure:
        credentials = args.credentials or str(bus.auth.default_dir(args.namespace))
    tls = {}
    for flag, key in (
        (args.tls_certificate, "listen_certificate"),
        (args.tls_key, "listen_private_key"),
        (args.tls_root_ca, "root_ca_certificate"),
    ):
        if flag:
            path = Path(flag).resolve()
            if not path.is_file():
                p.error(f"{flag}: no such file")
            tls[key] = str(path)
    listen = args.listen or [f"tcp/0.0.0.0:{bus.DEFAULT_PORT}"]
    try:
        conf = router_config(listen, args.namespace, credentials, tls or None)
    except bus.CredentialsError as exc:
        print(f"brooks router-config: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(conf, indent=2))
    return 0
