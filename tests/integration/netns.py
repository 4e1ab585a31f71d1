"""Three network namespaces standing in for three machines, for multi-host tests.

Layout (``S`` is a subnet octet picked per run from the pid, one not routed in the root
namespace yet)::

    root 10.S.0.1 --veth-- 10.S.0.2 A 10.S.1.1 --veth-- 10.S.1.2 B
                                    A 10.S.2.1 --veth-- 10.S.2.2 C

A reaches B and C, the test process (root namespace) reaches A; B and C reach A only, so
everything they do passes through A's router, as on machines wired to one hub. Names carry
the pid (interface names stay within Linux's 15 characters). ``Hosts`` is a context manager:
every namespace and link it made is deleted on exit, also when the test fails.

``hosts()`` needs root and ``ip netns``: without them it fails under ``CI=true`` (with what is
missing) and skips elsewhere.
"""

from __future__ import annotations

import os
import subprocess

import pytest


def _ip(*args: str, netns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    """Run ``ip ARGS`` (in ``netns`` when given); CalledProcessError with stderr if it fails."""
    argv = ["ip", *(["-n", netns] if netns else []), *args]
    out = subprocess.run(argv, capture_output=True, text=True)
    if check and out.returncode != 0:
        raise subprocess.CalledProcessError(out.returncode, argv, out.stdout, out.stderr)
    return out


def _used_octets() -> set[int]:
    """Second octets of the 10.0.0.0/8 networks the root namespace already routes."""
    out = _ip("-4", "route", "show", check=False).stdout
    used = set()
    for line in out.splitlines():
        first = line.split()[0] if line.split() else ""
        parts = first.split("/")[0].split(".")
        if len(parts) == 4 and parts[0] == "10" and parts[1].isdigit():
            used.add(int(parts[1]))
    return used


def pick_octet(pid: int, used: set[int]) -> int:
    """A second octet in 10-249 for this run's 10.S.0.0/16: from ``pid``, skipping ``used``."""
    for step in range(240):
        octet = 10 + (pid + step) % 240
        if octet not in used:
            return octet
    raise RuntimeError("no free 10.S.0.0/16 network for the test namespaces")


class Hosts:
    """Namespaces ``a``, ``b``, ``c`` and their links; ``exec(host, argv)`` wraps a command
    to run inside a host; ``addr`` holds each host's addresses (``a_root``: A on the root link,
    ``a_b``/``a_c``: A on the links to B and C, ``b``, ``c``, ``root``)."""

    def __init__(self, tag: str | None = None):
        self.tag = tag or str(os.getpid())
        s = pick_octet(int(self.tag) if self.tag.isdigit() else os.getpid(), _used_octets())
        self.octet = s
        self.ns = {h: f"brooks-{h}-{self.tag}" for h in "abc"}
        self.addr = {
            "root": f"10.{s}.0.1",
            "a_root": f"10.{s}.0.2",
            "a_b": f"10.{s}.1.1",
            "b": f"10.{s}.1.2",
            "a_c": f"10.{s}.2.1",
            "c": f"10.{s}.2.2",
        }
        self._root_if = f"bR{self.tag}"[:15]
        self._made: list[str] = []

    def __enter__(self) -> Hosts:
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _build(self) -> None:
        """Make the namespaces, bring loopback up, wire the three links."""
        for ns in self.ns.values():
            _ip("netns", "add", ns)
            self._made.append(ns)
            _ip("link", "set", "lo", "up", netns=ns)
        a, b, c = self.ns["a"], self.ns["b"], self.ns["c"]
        t = self.tag
        # root <-> A: the root end stays in the root namespace
        self._link(self._root_if, None, self.addr["root"], f"bA{t}"[:15], a, self.addr["a_root"])
        self._link(f"bAb{t}"[:15], a, self.addr["a_b"], f"bBa{t}"[:15], b, self.addr["b"])
        self._link(f"bAc{t}"[:15], a, self.addr["a_c"], f"bCa{t}"[:15], c, self.addr["c"])

    def _link(self, if1: str, ns1: str | None, ip1: str, if2: str, ns2: str, ip2: str) -> None:
        """A veth pair: ``if1`` (address ``ip1``) in ``ns1`` (None: root), ``if2`` in ``ns2``;
        /24 networks, both ends up."""
        _ip("link", "add", if1, "type", "veth", "peer", "name", if2)
        if ns1 is None:
            self._made.append(f"link:{if1}")
        else:
            _ip("link", "set", if1, "netns", ns1)
        _ip("link", "set", if2, "netns", ns2)
        for ifname, ns, ip in ((if1, ns1, ip1), (if2, ns2, ip2)):
            _ip("addr", "add", f"{ip}/24", "dev", ifname, netns=ns)
            _ip("link", "set", ifname, "up", netns=ns)

    def exec(self, host: str, argv: list[str]) -> list[str]:
        """``argv`` run inside ``host``'s namespace (``ip netns exec`` execs it: same pid)."""
        return ["ip", "netns", "exec", self.ns[host], *argv]

    def close(self) -> None:
        """Delete every link and namespace made (each attempted; errors ignored). Processes
        still inside a namespace keep it alive until they exit: stop them first."""
        for item in reversed(self._made):
            if item.startswith("link:"):
                _ip("link", "del", item[5:], check=False)
            else:
                _ip("netns", "del", item, check=False)
        self._made.clear()


def netns_problem() -> str | None:
    """Why network namespaces cannot be made here (None: they can)."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    probe = f"brooks-probe-{os.getpid()}"
    try:
        made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    except FileNotFoundError:
        return "no `ip` command (iproute2)"
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def hosts() -> Hosts:
    """A ``Hosts`` to enter (``with hosts() as h:``); pytest.fail under CI, skip elsewhere,
    when network namespaces cannot be made."""
    why = netns_problem()
    if why:
        why = f"multi-host test: {why}"
        if os.environ.get("CI") == "true":
            pytest.fail(why)
        pytest.skip(why)
    return Hosts()
