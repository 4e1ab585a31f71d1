"""docker/compose.yaml, checked for real without Docker (the machines have no engine).

Every service's command goes through Brooks' own parsers: ``brooks credentials`` and ``brooks
router-config`` run (the container's ``/creds`` mapped to a temporary folder) and their config
loads as a Zenoh config; each ``brooks up`` goes through its whole ``cli`` (flags, stack options,
``--services``, credentials) and stops where it would start the stack. Then the layout: the
three hosts share the stack options and split its table between them, each row once; volumes
and networks are declared, the credentials volume is mounted where ``--credentials`` points,
the dashboard's port is published, builds point at files that exist. When ``docker compose``
works here, ``docker compose config -q`` must accept the file too.
"""

from __future__ import annotations

import json
import shlex
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
import zenoh

from brooks import node
from brooks.launch import router as router_cli
from brooks.launch import up
from brooks.launch.table import build_table

DOCKER = Path(__file__).resolve().parents[2] / "docker"
COMPOSE = DOCKER / "compose.yaml"
HOSTS = {"host-a": "a", "host-b": "b", "host-c": "c"}
"""Compose service -> the supervisor's --host (tests/integration/test_multihost.py's layout)."""


def load() -> dict:
    """compose.yaml as a dict (YAML merge keys resolved)."""
    return yaml.safe_load(COMPOSE.read_text())


def dockerfile(svc: dict) -> Path:
    """The Dockerfile a service builds from (its context is relative to compose.yaml)."""
    build = svc["build"]
    return (COMPOSE.parent / build["context"] / build["dockerfile"]).resolve()


def entrypoint(path: Path) -> list[str]:
    """The exec-form ENTRYPOINT of a Dockerfile."""
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("ENTRYPOINT ")]
    assert lines, f"{path}: no ENTRYPOINT"
    return json.loads(lines[-1].removeprefix("ENTRYPOINT "))


def copied(svc: dict) -> list[Path]:
    """The build-context paths a service's Dockerfile COPYs (``--from`` stages left out)."""
    context = (COMPOSE.parent / svc["build"]["context"]).resolve()
    out = []
    for line in dockerfile(svc).read_text().splitlines():
        words = line.split()
        if words[:1] == ["COPY"] and not any(w.startswith("--from") for w in words):
            out += [context / w for w in words[1:-1]]
    return out


def argv(svc: dict) -> list[str]:
    """What a service's container runs: its entrypoint (or the image's) and its command."""
    command = svc.get("command", [])
    command = shlex.split(command) if isinstance(command, str) else list(command)
    return list(svc.get("entrypoint") or entrypoint(dockerfile(svc))) + command


def shell_commands(script: str) -> list[tuple[list[str], str | None]]:
    """``A && B > FILE`` as [(A's words, None), (B's words, FILE)]; anything else in the shell
    script (pipes, ``;``, substitutions) fails the test: keep the one-shot plain."""
    lex = shlex.shlex(script, posix=True, punctuation_chars=True)
    lex.whitespace_split = True
    words = list(lex)
    steps, current = [], []
    for w in [*words, "&&"]:
        if w == "&&":
            out = None
            if ">" in current:
                i = current.index(">")
                assert i == len(current) - 2, f"redirect not at the end: {current}"
                out, current = current[-1], current[:i]
            steps.append((current, out))
            current = []
        else:
            plain = w == ">" or not set(w) & set("|;&<>$`()")
            assert plain, f"unsupported shell in {script!r}: {w!r}"
            current.append(w)
    return steps


def mounts(svc: dict) -> dict[str, tuple[str, bool]]:
    """Container path -> (volume or host path, read-only?) for a service's volumes."""
    out = {}
    for v in svc.get("volumes", []):
        source, target, *mode = v.split(":")
        out[target] = (source, mode == ["ro"])
    return out


def host_path(path: str, svc: dict, tmp: Path) -> Path:
    """Where a container path lands in this test: a mounted volume's path maps into ``tmp``;
    a path on no mount fails (it would vanish with the container)."""
    for target, (source, _ro) in mounts(svc).items():
        if path == target or path.startswith(target + "/"):
            return tmp / source / path[len(target) :].lstrip("/")
    raise AssertionError(f"{path} is on no volume of the service")


def mapped(words: list[str], svc: dict, tmp: Path) -> list[str]:
    """``words`` with every container path under a mount (alone or as ``--flag=PATH``) mapped."""
    out = []
    for w in words:
        flag, eq, value = w.rpartition("=") if w.startswith("--") else ("", "", w)
        if value.startswith("/") and any(value.startswith(t) for t in mounts(svc)):
            value = str(host_path(value, svc, tmp))
        out.append(f"{flag}{eq}{value}")
    return out


def run_up(words: list[str], monkeypatch) -> dict:
    """Run ``brooks up``'s cli on ``words`` up to where it would start the stack; the
    arguments it would have started it with (SystemExit 2 for a bad flag or value)."""
    seen = {}

    def fake_run(args, main, opts, port, connect, namespace, log_dir, **kw):
        seen.update(opts=opts, connect=connect, namespace=namespace, **kw)
        return 0

    monkeypatch.setattr(node, "run", fake_run)
    assert up.cli(words) == 0
    return seen


def check_brooks(words: list[str], svc: dict, tmp: Path, monkeypatch, capsys, out=None):
    """Run one ``brooks`` command of a service through Brooks' own cli; what it yields."""
    assert words and words[0] == "brooks", words
    name, rest = words[1], mapped(words[2:], svc, tmp)
    if name == "credentials":
        assert router_cli.cli_credentials(rest) == 0
        return None
    if name == "router-config":
        capsys.readouterr()
        assert router_cli.cli_router_config(rest) == 0
        text = capsys.readouterr().out
        assert out, "router-config's output goes nowhere"
        target = host_path(out, svc, tmp)
        target.write_text(text)
        zenoh.Config.from_file(str(target))  # Zenoh's own parser accepts it
        return json.loads(text)
    if name == "up":
        return run_up(rest, monkeypatch)
    raise AssertionError(f"unexpected command brooks {name}")


def validate(compose: dict, tmp: Path, monkeypatch, capsys) -> dict:
    """Check every service of ``compose`` (see the module doc); returns service -> result."""
    services = compose["services"]
    volumes, networks = set(compose.get("volumes", {})), set(compose.get("networks", {}))
    for name, svc in services.items():
        assert dockerfile(svc).is_file(), f"{name}: {dockerfile(svc)} is missing"
        for path in copied(svc):
            assert path.exists(), f"{name}: {dockerfile(svc).name} copies {path}, missing"
        for source, _ro in mounts(svc).values():
            assert source in volumes, f"{name}: volume {source!r} is not declared"
        for net in svc.get("networks", []):
            assert net in networks, f"{name}: network {net!r} is not declared"
        for dep in svc.get("depends_on", {}):
            assert dep in services, f"{name}: depends on unknown {dep!r}"
    results: dict = {}
    order = sorted(services, key=lambda n: n != "credentials")  # secrets before anything else
    for name in order:
        svc = services[name]
        words = argv(svc)
        if words[:2] == ["sh", "-c"]:
            assert len(words) == 3, f"{name}: sh -c takes one script"
            steps = shell_commands(words[2])
            results[name] = [check_brooks(w, svc, tmp, monkeypatch, capsys, o) for w, o in steps]
        elif words[0] == "brooks":
            results[name] = check_brooks(words, svc, tmp, monkeypatch, capsys)
        elif words[0] == "zenohd":
            assert words[1] == "-c" and len(words) == 3, f"{name}: {words}"
            config = host_path(words[2], svc, tmp)
            assert config.is_file(), f"{name}: {words[2]} is written by no one-shot service"
            results[name] = json.loads(config.read_text())
        else:
            raise AssertionError(f"{name}: runs {words[0]!r}, neither brooks nor zenohd")
    return results


def test_compose_file(tmp_path, monkeypatch, capsys):
    compose = load()
    services = compose["services"]
    results = validate(compose, tmp_path, monkeypatch, capsys)

    router = results["router"]
    assert "access_control" in router and router["access_control"]["enabled"]
    dictionary = router["transport"]["auth"]["usrpwd"]["dictionary_file"]
    assert Path(dictionary) == tmp_path / "creds" / "users.txt"
    (listen,) = router["listen"]["endpoints"]
    router_port = listen.rsplit(":", 1)[1]
    assert f"{router_port}:{router_port}" in services["router"]["ports"]

    ups = {name: results[name] for name in HOSTS}
    opts = [replace(r["opts"], viewer_host="") for r in ups.values()]
    assert all(o == opts[0] for o in opts), "the hosts must give the same stack options"
    table = build_table(ups["host-a"]["opts"])
    taken: list[str] = []
    for name, r in ups.items():
        assert r["host"] == HOSTS[name]
        assert r["connect"] == [f"tcp/router:{router_port}"]
        assert "router" in services[name]["depends_on"]
        assert r["credentials"] == str(tmp_path / "creds"), "--credentials is not the volume"
        assert set(services[name]["networks"]) & set(services["router"]["networks"])
        taken += [s.name for s in up.select_services(table, r["services"])]
    assert sorted(taken) == sorted(s.name for s in table), "each row on exactly one host"

    a = ups["host-a"]["opts"]
    assert a.viewer and a.viewer_host == "0.0.0.0"
    assert "viewer" in ups["host-a"]["services"]
    assert f"{a.viewer_port}:{a.viewer_port}" in services["host-a"]["ports"]

    one_shot = services["credentials"]
    assert mounts(one_shot)["/creds"] == ("creds", False)  # it writes there; the rest read
    for name in ("router", *HOSTS):
        assert mounts(services[name])["/creds"] == ("creds", True), name
        assert services[name]["depends_on"]  # nothing starts before its secrets exist
    cond = services["router"]["depends_on"]["credentials"]["condition"]
    assert cond == "service_completed_successfully"

    docker_compose(capsys)


def docker_compose(capsys) -> None:
    """``docker compose config -q`` on the file when compose works here; else a note."""
    try:
        found = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        found = None
    if found is None or found.returncode != 0:
        with capsys.disabled():
            print("\nnote: `docker compose` is not available here; checked compose.yaml alone")
        return
    done = subprocess.run(
        ["docker", "compose", "-f", str(COMPOSE), "config", "-q"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize(
    "service, bad",
    [
        ("host-b", "--no-such-flag"),
        ("host-c", "--services=behaviours,planner"),
        ("host-a", "--host=a b"),
    ],
)
def test_a_wrong_command_fails(tmp_path, monkeypatch, capsys, service, bad):
    """The checks are not vacuous: one wrong word in one command fails them."""
    compose = load()
    compose["services"][service]["command"].append(bad)
    with pytest.raises(SystemExit) as exc:
        validate(compose, tmp_path, monkeypatch, capsys)
    assert exc.value.code == 2


def test_a_misplaced_credentials_folder_fails(tmp_path, monkeypatch, capsys):
    compose = load()
    cmd = compose["services"]["host-c"]["command"]
    cmd[cmd.index("--credentials=/creds")] = "--credentials=/etc/brooks"
    with pytest.raises((SystemExit, AssertionError)):
        validate(compose, tmp_path, monkeypatch, capsys)
