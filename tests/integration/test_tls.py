"""TLS between a router and its hosts: the real zenohd on ``tls/127.0.0.1:PORT`` with a
certificate from ``scripts/make-tls.sh``, locked with the stack's credentials and ACL.

A real ``brooks sim`` (sim role) joins over TLS with ``--cfg
transport/link/tls/root_ca_certificate:"ca.pem"``; the test's operator session, trusting the
same CA through its endpoint (``tls/127.0.0.1:PORT#root_ca_certificate_file=ca.pem``, the form
``brooks up --connect`` hands to its children), receives its clock. A behaviour that forges
the clock over the same TLS router is dropped by the ACL. Clients that do not trust the CA
(none given, another CA) cannot connect, nor can a plain TCP client, nor one without
credentials.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
import zenoh

from brooks import bus
from brooks.codec import decode, encode
from brooks.messages import Clock
from brooks.procs import Child, free_port
from tests.conftest import wait_for
from tests.integration.zenohd_proc import Zenohd

ROOT = Path(__file__).resolve().parents[2]
MAKE_TLS = ROOT / "scripts" / "make-tls.sh"
CA_KEY = "transport/link/tls/root_ca_certificate"
"""The client's config entry naming the CA it trusts (zenoh 1.10's DEFAULT_CONFIG.json5)."""
FORGED_TICK = 999_999


def make_tls(folder: Path, *names: str) -> Path:
    """Run scripts/make-tls.sh into ``folder`` for ``names``; the folder."""
    subprocess.run(["bash", str(MAKE_TLS), str(folder), *names], check=True, capture_output=True)
    return folder


def client(
    port: int, ns: str, creds: Path | None, role: str, scheme="tls", ca=None, in_endpoint=False
):
    """A client config of the TLS router: logged in as ``role`` (no credentials when
    ``creds`` is None), trusting ``ca`` (None: Zenoh's default, the WebPKI roots) by the
    config entry, or by the endpoint's own configuration when ``in_endpoint``."""
    endpoint = f"{scheme}/127.0.0.1:{port}"
    if in_endpoint:
        endpoint, ca = f"{endpoint}#root_ca_certificate_file={ca}", None
    conf = bus.BusConfig(
        connect=[endpoint],
        namespace=ns,
        credentials=str(creds) if creds else None,
        role=role,
        connect_timeout=1.5,
    )
    if ca is not None:
        conf.overrides[CA_KEY] = json.dumps(str(ca))
    return conf


@pytest.fixture
def tls_router(tmp_path):
    """zenohd on tls/127.0.0.1:PORT, certificate for localhost and 127.0.0.1, credentials on."""
    tls = make_tls(tmp_path / "tls", "localhost", "127.0.0.1")
    creds = bus.auth.create(tmp_path / "creds")
    ns, port = f"t{uuid.uuid4().hex[:8]}", free_port()
    entries = {
        "listen_certificate": str(tls / "router.pem"),
        "listen_private_key": str(tls / "router.key"),
    }
    router = Zenohd(tmp_path, port, ns, str(creds), listen=[f"tls/127.0.0.1:{port}"], tls=entries)
    yield router, port, ns, creds, tls
    router.close()


def test_make_tls_files_and_modes(tmp_path):
    tls = make_tls(tmp_path / "tls", "router", "10.0.0.1")
    assert os.stat(tls).st_mode & 0o777 == 0o700
    for name, mode in (("ca.key", 0o600), ("router.key", 0o600), ("ca.pem", 0o644)):
        assert os.stat(tls / name).st_mode & 0o777 == mode, name
    san = subprocess.run(
        ["openssl", "x509", "-in", str(tls / "router.pem"), "-noout", "-ext", "subjectAltName"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "DNS:router" in san and "IP Address:10.0.0.1" in san, san
    ca = (tls / "ca.pem").read_bytes()
    make_tls(tls, "router")  # a second run keeps the CA and signs a new router certificate
    assert (tls / "ca.pem").read_bytes() == ca


@pytest.mark.timeout(60)
def test_tls_router_with_credentials(tls_router, tmp_path):
    router, port, ns, creds, tls = tls_router
    ca = tls / "ca.pem"
    # brooks router-config's --tls-* flags give the same config the router runs on
    printed = subprocess.run(
        [
            *(sys.executable, "-m", "brooks", "router-config", "--namespace", ns),
            *("--credentials", str(creds)),
            *("--listen", f"tls/127.0.0.1:{port}"),
            *("--tls-certificate", str(tls / "router.pem"), "--tls-key", str(tls / "router.key")),
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert json.loads(printed) == json.loads(router.config.read_text())

    sim = Child(
        "sim",
        [
            *("sim", "--mode", "realtime", "--map", "arena", "--seed", "1"),
            *("--connect", f"tls/127.0.0.1:{port}", "--namespace", ns),
            *("--credentials", str(creds), "--cfg", f"{CA_KEY}:{json.dumps(str(ca))}"),
        ],
        tmp_path / "sim.log",
    )
    ticks: list[int] = []
    lock = threading.Lock()

    def keep(sample):
        msg = decode(bytes(sample.payload.to_bytes()), Clock)
        with lock:
            ticks.append(msg.tick)

    try:
        with bus.open_session(
            client(port, ns, creds, "operator", ca=ca, in_endpoint=True)
        ) as operator:
            keys = bus.BusConfig(namespace=ns).keys
            sub = operator.declare_subscriber(keys.clock(), keep)
            wait_for(lambda: len(ticks) >= 3, 20, what="a clock over TLS")
            with bus.open_session(client(port, ns, creds, "behaviour", ca=ca)) as forger:
                pub = bus.publisher(forger, keys.clock())
                for _ in range(10):
                    pub.put(encode(Clock(FORGED_TICK, 0.0, "realtime", 1.0, False)))
                    time.sleep(0.05)
                with lock:
                    seen = len(ticks)
                wait_for(lambda: len(ticks) >= seen + 3, 10, what="the sim's clock afterwards")
            sub.undeclare()
        with lock:
            assert FORGED_TICK not in ticks, "a behaviour's forged clock got through the ACL"
            assert ticks == sorted(ticks), ticks
    finally:
        sim.stop()
        print(sim.log_text()[-3000:])  # shown when the test fails

    other = make_tls(tmp_path / "other", "localhost", "127.0.0.1")
    refused = {
        "no CA (Zenoh's default roots)": client(port, ns, creds, "operator"),
        "another CA": client(port, ns, creds, "operator", ca=other / "ca.pem"),
        "plain TCP": client(port, ns, creds, "operator", scheme="tcp"),
        "no credentials": client(port, ns, None, "", ca=ca),
    }
    for why, conf in refused.items():
        with pytest.raises(zenoh.ZError):
            bus.open_session(conf).close()
            pytest.fail(f"{why}: connected to the TLS router")
    assert "UnknownCA" in router.log(20000), router.log()
