"""deploy/compose.yaml: validated by `docker compose config` where a Docker client with
compose exists, and always by parsing it against the launcher's own service table."""

from __future__ import annotations

import shutil
import subprocess
import tomllib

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


def test_compose_router_is_a_stock_zenoh_router_on_7447():
    router = _compose()["services"]["router"]
    assert router["image"].startswith("eclipse/zenoh:")
    assert "7447:7447" in router["ports"]
    assert "--no-multicast-scouting" in router["command"]


def test_compose_services_run_real_entry_points_against_the_router():
    scripts = _console_scripts()
    for name, svc in _compose()["services"].items():
        if name == "router":
            continue
        cmd = svc["command"]
        assert cmd[0] in scripts, f"{name}: {cmd[0]} is no console script of the project"
        assert cmd[cmd.index("--connect") + 1] == "tcp/router:7447"
        assert svc["image"] == "roller-grasper:latest"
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
