"""``--tls-root-ca``: a bus flag every service and ``brooks up`` take, carried to children."""

from __future__ import annotations

import argparse
import json

import pytest

from brooks import bus


def parse(argv):
    p = argparse.ArgumentParser()
    bus.add_bus_args(p, "sim")
    return bus.bus_from_args(p.parse_args(argv), p)


def test_tls_root_ca_is_absolute_carried_and_configured(tmp_path, monkeypatch):
    (tmp_path / "ca.pem").write_text("-----BEGIN CERTIFICATE-----\n")
    monkeypatch.chdir(tmp_path)
    cfg = parse(["--connect", "tls/router:7447", "--tls-root-ca", "ca.pem"])
    assert cfg.tls_root_ca == str(tmp_path / "ca.pem")
    args = cfg.to_args()
    assert args[args.index("--tls-root-ca") + 1] == str(tmp_path / "ca.pem")
    conf = bus.zenoh_config(cfg)
    assert json.loads(conf.get_json("transport/link/tls/root_ca_certificate")) == str(
        tmp_path / "ca.pem"
    )


def test_missing_tls_root_ca_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(["--tls-root-ca", str(tmp_path / "absent.pem")])
    assert exc.value.code == 2
    assert "absent.pem: no such file" in capsys.readouterr().err


def test_no_tls_root_ca_leaves_the_config_alone():
    cfg = parse([])
    assert cfg.tls_root_ca is None and "--tls-root-ca" not in cfg.to_args()
