"""deploy/compose.yaml: validated by `docker compose config` where a Docker client with
compose exists, and always by parsing it against the launcher's own service table. The real
run, deploy/test-compose.sh (build, up, plan, manipulate, sim restart, down), runs only with
RG_TEST_COMPOSE=1 (it needs root, dockerd and several minutes): its committed log is
deploy/test-compose.log."""

from __future__ import annotations

import os
import shutil
import subprocess
import tomllib

import pytest

import yaml

from rg_stack.launcher import BACKEND_SERVICES
from tests.zenoh_helpers import REPO

COMPOSE = REPO / "deploy" / "compose.yaml"


def _compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def _console_scripts() -> set[str]:
    scripts = set()
    for pp in [REPO / "stack" / "pyproject.toml", *(REPO / "services").glob("*/pyproject.toml")]:
        scripts |= set(tomllib.loads(pp.read_text())["project"].get("scripts", {}))
    return scripts


def test_compose_profiles_match_the_launcher_backends():
    services = _compose()["services"]
    for profile, names in BACKEND_SERVICES.items():
        # a service configured differently per profile has one compose entry per profile: NAME_<profile>
        in_profile = {n.removesuffix(f"_{profile}") for n, s in services.items() if profile in s.get("profiles", [])}
        assert in_profile == set(names) | {"router", "recorder"}, profile
    secured = {n.removesuffix("_secure") for n, s in services.items() if "secure" in s.get("profiles", [])}
    assert secured == set(BACKEND_SERVICES["sim"]) | {"router", "recorder"}


def test_compose_router_is_the_stock_zenoh_router_by_default_on_the_host_loopback():
    services = _compose()["services"]
    router = services["router"]
    assert router["image"] == "${RG_ROUTER_IMAGE:-eclipse/zenoh:1.10.2}"
    assert router["command"] == ["--no-multicast-scouting", "-l", "tcp/127.0.0.1:${RG_PORT:-7447}"]
    assert services["router_secure"]["command"][:2] == ["-c", "/etc/rg/router_secure.json5"]
    for name, svc in services.items():  # host networking only: nothing published, no bridge
        assert svc["network_mode"] == "host", name
        assert "ports" not in svc, name


def test_rg_router_takes_the_stock_routers_flags():
    from rg_stack import router

    with pytest.raises(SystemExit) as e:  # parses, then --help exits 0
        router.main(["--no-multicast-scouting", "-l", "tcp/127.0.0.1:1", "-c", "x.json5", "--help"])
    assert e.value.code == 0


def test_compose_services_run_real_entry_points_against_the_router():
    scripts = _console_scripts()
    for name, svc in _compose()["services"].items():
        if name == "router":
            continue
        if name.startswith("router"):
            continue
        cmd = svc["command"]
        assert cmd[0] in scripts, f"{name}: {cmd[0]} is no console script of the project"
        want = "tls/localhost:${RG_PORT:-7447}" if name.endswith("_secure") else "tcp/127.0.0.1:${RG_PORT:-7447}"
        assert cmd[cmd.index("--connect") + 1] == want, name
        planner = name.startswith("planner")
        assert svc["image"] == ("roller-grasper-planner:latest" if planner else "roller-grasper:latest"), name
        assert svc["build"]["target"] == ("planner" if planner else "runtime"), name
        assert svc["build"]["dockerfile"] == "deploy/Dockerfile"
        assert (REPO / svc["build"]["dockerfile"]).exists()


def test_docker_compose_config_when_available():
    docker = shutil.which("docker")
    has_compose = docker and subprocess.run([docker, "compose", "version"], capture_output=True).returncode == 0
    if not has_compose:
        # no compose here: the parsing tests above are the validation
        assert yaml.safe_load(COMPOSE.read_text())["name"] == "roller-grasper"
        return
    for profile in BACKEND_SERVICES:
        out = subprocess.run([docker, "compose", "-f", str(COMPOSE), "--profile", profile, "config", "-q"], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr


@pytest.mark.skipif(os.environ.get("RG_TEST_COMPOSE") != "1", reason="the real compose run: set RG_TEST_COMPOSE=1 (root, dockerd)")
def test_compose_really_runs():
    out = subprocess.run(["bash", str(REPO / "deploy" / "test-compose.sh")], capture_output=True, text=True, timeout=3600)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
    assert "PASS: deploy/test-compose.sh" in out.stdout
