"""brooks.bus.auth and brooks router-config: the credentials folder, its refusals, the ACL's
grants per role, and the zenohd config the CLI prints (no bus, no router here)."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys

import pytest

from brooks.bus import auth
from brooks.launch.router import cli_router_config, router_config

NS = "acl"


def mode(path) -> int:
    """The permission bits of ``path``."""
    return stat.S_IMODE(os.stat(path).st_mode)


def test_create_makes_private_folder_and_files(tmp_path):
    folder = auth.create(tmp_path / "creds")
    assert mode(folder) == 0o700
    names = sorted(p.name for p in folder.iterdir())
    assert names == sorted([f"{r}.secret" for r in auth.ROLES] + [auth.DICTIONARY])
    for p in folder.iterdir():
        assert mode(p) == 0o600, p
    passwords = {auth.secret(folder, r)[1] for r in auth.ROLES}
    assert len(passwords) == len(auth.ROLES)  # one fresh password per role


def test_create_twice_keeps_the_secrets_and_the_dictionary_matches(tmp_path):
    folder = auth.create(tmp_path / "creds")
    before = {r: auth.secret(folder, r) for r in auth.ROLES}
    (folder / "viewer.secret").unlink()  # one role lost its secret: only that one is remade
    auth.create(folder)
    after = {r: auth.secret(folder, r) for r in auth.ROLES}
    assert {r: v for r, v in after.items() if r != "viewer"} == {
        r: v for r, v in before.items() if r != "viewer"
    }
    assert after["viewer"] != before["viewer"]
    lines = (folder / auth.DICTIONARY).read_text().splitlines()
    assert lines == [f"{u}:{p}" for u, p in (after[r] for r in auth.ROLES)]
    assert mode(folder / auth.DICTIONARY) == 0o600


def test_create_tightens_an_open_folder(tmp_path):
    folder = tmp_path / "creds"
    folder.mkdir(mode=0o755)
    os.chmod(folder, 0o755)
    auth.create(folder)
    assert mode(folder) == 0o700


def test_secret_missing_file_names_it(tmp_path):
    with pytest.raises(auth.CredentialsError) as err:
        auth.secret(tmp_path, "arbiter")
    text = str(err.value)
    assert str(tmp_path / "arbiter.secret") in text and "cannot read" in text


@pytest.mark.parametrize(
    "content",
    ["arbiter", "arbiter:", "sim:pw", ":pw", "arbiter:pw\nsecond:line", ""],
    ids=["no-colon", "no-password", "wrong-user", "no-user", "two-lines", "empty"],
)
def test_secret_malformed_line(tmp_path, content):
    path = tmp_path / "arbiter.secret"
    path.write_text(content)
    os.chmod(path, 0o600)
    with pytest.raises(auth.CredentialsError) as err:
        auth.secret(tmp_path, "arbiter")
    assert str(path) in str(err.value) and "expected one line" in str(err.value)


@pytest.mark.parametrize("bits", [0o644, 0o640, 0o604])
def test_secret_readable_by_others_is_refused(tmp_path, bits):
    folder = auth.create(tmp_path / "creds")
    path = folder / "behaviour.secret"
    os.chmod(path, bits)
    with pytest.raises(auth.CredentialsError) as err:
        auth.secret(folder, "behaviour")
    assert str(path) in str(err.value) and "readable by others" in str(err.value)
    assert f"{bits:o}" in str(err.value)


def test_unknown_role_refused(tmp_path):
    folder = auth.create(tmp_path / "creds")
    with pytest.raises(auth.CredentialsError, match="unknown role 'root'"):
        auth.secret(folder, "root")
    with pytest.raises(auth.CredentialsError, match="unknown role"):
        auth.client_settings(folder, "")


def test_client_and_router_settings(tmp_path):
    folder = auth.create(tmp_path / "creds")
    client = auth.client_settings(folder, "mapper")
    assert json.loads(client["transport/auth/usrpwd/user"]) == "mapper"
    assert json.loads(client["transport/auth/usrpwd/password"]) == auth.secret(folder, "mapper")[1]
    router = auth.router_settings(folder, NS)
    assert json.loads(router["transport/auth/usrpwd/dictionary_file"]) == str(
        (folder / auth.DICTIONARY).resolve()
    )
    assert json.loads(router["access_control"]) == auth.acl(NS)
    (folder / auth.DICTIONARY).unlink()
    with pytest.raises(auth.CredentialsError, match="no router dictionary"):
        auth.router_settings(folder, NS)


# --- the ACL's grants ---------------------------------------------------------------------------
BEHAVIOURS = ("avoid", "follow")
"""The behaviours that have their own users in these ACL tests."""
USERS = (*auth.ROLES, "behaviour.avoid", "behaviour.follow")


def grants(ns: str = NS) -> dict[str, list[dict]]:
    """user -> the rules (dicts) that apply to it, from ``acl(ns, BEHAVIOURS)``."""
    conf = auth.acl(ns, BEHAVIOURS)
    rules = {r["id"]: r for r in conf["rules"]}
    users = {s["id"]: s["usernames"] for s in conf["subjects"]}
    out: dict[str, list[dict]] = {role: [] for role in USERS}
    for policy in conf["policies"]:
        for subject in policy["subjects"]:
            for user in users[subject]:
                out[user] += [rules[r] for r in policy["rules"]]
    return out


def allowed(role: str, message: str, key: str, flow: str = "ingress") -> bool:
    """Does a rule grant ``role`` ``message`` on exactly the key expression ``key``?"""
    return any(
        message in r["messages"] and key in r["key_exprs"] and flow in r["flows"]
        for r in grants()[role]
    )


def holders(message: str, key: str) -> set[str]:
    """The roles granted ``message`` (ingress) on ``key``."""
    return {role for role in USERS if allowed(role, message, key)}


def test_acl_is_default_deny_and_every_rule_is_an_allow_in_the_namespace():
    conf = auth.acl(NS, BEHAVIOURS)
    assert conf["enabled"] is True and conf["default_permission"] == "deny"
    for rule in conf["rules"]:
        assert rule["permission"] == "allow"
        assert all(k.startswith(f"{NS}/") for k in rule["key_exprs"]), rule
    assert {u for s in conf["subjects"] for u in s["usernames"]} == set(USERS)
    used = {r for p in conf["policies"] for r in p["rules"]}
    assert used == {r["id"] for r in conf["rules"]}  # no rule forgotten in the policies


def test_acl_puts_per_role():
    assert holders("put", f"{NS}/*/cmd") == {"arbiter"}
    assert holders("put", f"{NS}/*/arbiter/status") == {"arbiter"}
    assert holders("put", f"{NS}/*/desire/*") == set()  # no one speaks for every behaviour
    assert holders("put", f"{NS}/*/desire/avoid") == {"behaviour.avoid"}
    assert holders("put", f"{NS}/*/desire/follow") == {"behaviour.follow"}
    for topic in ("sonar", "odom", "truth"):
        assert holders("put", f"{NS}/*/{topic}") == {"sim"}
    assert holders("put", f"{NS}/clock") == {"sim"}
    for topic in ("pose", "points", "lines"):
        assert holders("put", f"{NS}/*/map/{topic}") == {"mapper"}
    assert holders("put", f"{NS}/services/*") == {"supervisor"}
    # nobody else may put: viewer and operator have no ingress put at all
    assert not any(
        "put" in r["messages"] and "ingress" in r["flows"]
        for role in ("viewer", "operator")
        for r in grants()[role]
    )


def test_acl_behaviour_has_no_rule_for_cmd_or_sensors():
    for key in (f"{NS}/*/cmd", f"{NS}/*/sonar", f"{NS}/clock", f"{NS}/**"):
        assert not allowed("behaviour", "put", key), key
    assert not allowed("behaviour", "query", f"{NS}/sim/control")
    assert not allowed("behaviour", "declare_queryable", f"{NS}/sim/control")


def test_acl_queries_of_control_and_supervisors():
    assert holders("query", f"{NS}/sim/control") == {"operator", "supervisor"}
    assert holders("query", f"{NS}/supervisor/*") == {"operator"}
    everyone = set(USERS)
    for key in (f"{NS}/world", f"{NS}/*/info", f"{NS}/*/map/snapshot"):
        assert holders("query", key) == everyone, key


def test_acl_queryables_per_role():
    assert holders("declare_queryable", f"{NS}/sim/control") == {"sim"}
    assert holders("declare_queryable", f"{NS}/world") == {"sim"}
    assert holders("declare_queryable", f"{NS}/*/info") == {"sim"}
    assert holders("declare_queryable", f"{NS}/*/map/snapshot") == {"mapper"}
    assert holders("declare_queryable", f"{NS}/supervisor/*") == {"supervisor"}
    for role in auth.ROLES:  # a queryable that may not reply is no queryable
        for r in grants()[role]:
            if "declare_queryable" in r["messages"] and "ingress" in r["flows"]:
                assert "reply" in r["messages"], (role, r["id"])


def test_acl_everyone_reads_the_namespace_and_holds_tokens():
    for role in auth.ROLES:
        assert allowed(role, "declare_subscriber", f"{NS}/**")
        assert allowed(role, "liveliness_token", f"{NS}/alive/*")
        assert allowed(role, "declare_subscriber", f"{NS}/**", flow="egress")
        assert allowed(role, "put", f"{NS}/**", flow="egress")


def test_acl_only_behaviours_and_arbiters_hold_a_robots_tokens():
    # a viewer's stray r0/alive/behaviour/ghost made the lock-step arbiter wait 1 s a tick
    assert holders("liveliness_token", f"{NS}/*/alive/behaviour/*") == set()
    assert holders("liveliness_token", f"{NS}/*/alive/behaviour/avoid") == {"behaviour.avoid"}
    assert holders("liveliness_token", f"{NS}/*/alive/controller/*") == {"arbiter"}
    tokens = {
        k
        for r in auth.acl(NS, BEHAVIOURS)["rules"]
        if "liveliness_token" in r["messages"] and "ingress" in r["flows"]
        for k in r["key_exprs"]
    }
    assert tokens == {
        f"{NS}/alive/*",
        f"{NS}/*/alive/behaviour/avoid",
        f"{NS}/*/alive/behaviour/follow",
        f"{NS}/*/alive/controller/*",
    }


def test_each_behaviour_has_its_own_secret_in_the_dictionary(tmp_path):
    folder = auth.create(tmp_path / "c", ["avoid", "follow"])
    assert auth.behaviour_names(folder) == ["avoid", "follow"]
    user, password = auth.secret(folder, "behaviour.avoid")
    assert user == "behaviour.avoid" and password != auth.secret(folder, "behaviour.follow")[1]
    assert f"behaviour.avoid:{password}\n" in (folder / auth.DICTIONARY).read_text()
    assert auth.is_role("behaviour.avoid") and not auth.is_role("behaviour.../x")
    with pytest.raises(auth.CredentialsError, match="unknown role"):
        auth.secret(folder, "behaviour.../../sim")
    with pytest.raises(auth.CredentialsError, match="not a key chunk"):
        auth.create(folder, ["a/b"])
    acl = json.loads(auth.router_settings(folder, NS)["access_control"])
    assert {"behaviour.avoid", "behaviour.follow"} <= {s["id"] for s in acl["subjects"]}


def test_acl_of_a_nested_namespace():
    conf = auth.acl("fleet/a")
    keys = {k for r in conf["rules"] for k in r["key_exprs"]}
    assert "fleet/a/*/cmd" in keys and all(k.startswith("fleet/a/") for k in keys)


# --- router-config ------------------------------------------------------------------------------
def test_router_config_locked_only_with_credentials(tmp_path):
    folder = auth.create(tmp_path / "creds")
    open_conf = router_config(["tcp/127.0.0.1:7999"], NS)
    assert "access_control" not in open_conf and "auth" not in open_conf["transport"]
    assert open_conf["listen"]["endpoints"] == ["tcp/127.0.0.1:7999"]
    assert open_conf["scouting"]["multicast"]["enabled"] is False
    locked = router_config(["tcp/127.0.0.1:7999"], NS, str(folder))
    assert locked["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(
        (folder / auth.DICTIONARY).resolve()
    )
    assert locked["access_control"] == auth.acl(NS)
    tls = router_config(["tls/0.0.0.0:7447"], NS, tls={"listen_certificate": "/c.pem"})
    assert tls["transport"]["link"]["tls"] == {"listen_certificate": "/c.pem"}


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    """``brooks router-config ARGV`` as a process."""
    return subprocess.run(
        [sys.executable, "-m", "brooks", "router-config", *argv],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_router_config_cli_prints_a_locked_config(tmp_path):
    folder = auth.create(tmp_path / "creds")
    out = run_cli("--listen", "tcp/127.0.0.1:7999", "--namespace", NS, "--credentials", str(folder))
    assert out.returncode == 0, out.stderr
    conf = json.loads(out.stdout)
    assert conf["access_control"] == auth.acl(NS)
    assert conf["transport"]["auth"]["usrpwd"]["dictionary_file"].endswith(auth.DICTIONARY)
    out = run_cli("--listen", "tcp/127.0.0.1:7999", "--insecure")
    assert out.returncode == 0, out.stderr
    assert "access_control" not in json.loads(out.stdout)


def test_router_config_cli_tls_paths(tmp_path, capsys):
    cert, key = tmp_path / "c.pem", tmp_path / "k.pem"
    cert.write_text("x")
    key.write_text("y")
    code = cli_router_config(["--insecure", "--tls-certificate", str(cert), "--tls-key", str(key)])
    assert code == 0
    tls = json.loads(capsys.readouterr().out)["transport"]["link"]["tls"]
    assert tls == {"listen_certificate": str(cert), "listen_private_key": str(key)}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--insecure", "--tls-key", "k.pem"], "go together"),
        (["--insecure", "--tls-certificate", "c.pem"], "go together"),
        (["--insecure", "--credentials", "DIR"], "not both"),
        (["--namespace", "bad ns", "--insecure"], "namespace"),
        (["--insecure", "--tls-certificate", "/no/c.pem", "--tls-key", "/no/k.pem"], "no such"),
        (["--bogus"], "unrecognized"),
    ],
)
def test_router_config_cli_bad_flags_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli_router_config(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_router_config_cli_folder_without_dictionary_exits_1(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = run_cli("--credentials", str(empty))
    assert out.returncode == 1
    assert "brooks router-config:" in out.stderr and "no router dictionary" in out.stderr
    assert str(empty.resolve() / auth.DICTIONARY) in out.stderr and not out.stdout
