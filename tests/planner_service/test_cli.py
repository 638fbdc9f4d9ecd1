"""``python -m rg_planner`` as a real subprocess: starts, answers, stops on SIGTERM; refuses to
start without a scorer, before touching Zenoh."""

from __future__ import annotations

import pytest
import re
import subprocess
import sys
from pathlib import Path

from rg_common import keys

from tests.planner_service._support import IDENTITY, QUARTER_TURN_Z, ask, cube_request, wait_serving
from tests.planner_service.test_service import assert_valid_path
from tests.zenoh_helpers import client, python_module, router, spawn, stop

HAND = "cli-test"
START_TIMEOUT_S = 60.0
README = Path(__file__).resolve().parents[2] / "services" / "planner" / "README.md"


def readme_snippets() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.DOTALL)


def run_snippet(code: str, ep: str) -> str:
    code = code.replace("tcp/127.0.0.1:7447", ep).replace("rg/rg3/", f"rg/{HAND}/")
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.mark.slow
def test_synthetic_service_answers_and_stops_on_sigterm():
    with router() as ep, client(ep) as s:
        proc = spawn(python_module("rg_planner", "--scorer", "synthetic", "--hand", HAND, "--connect", ep,
                                   "--workers", "1", "--restarts", "3"))
        try:
            wait_serving(s, START_TIMEOUT_S, key=keys.srv_plan(HAND))
            a = ask(s, cube_request(seed=1), key=keys.srv_plan(HAND))
            assert a.ok
            assert_valid_path(a.data, IDENTITY, QUARTER_TURN_Z)
            assert a.data["restarts"] == 3
            # the README's plain-zenoh clients (MessagePack, then JSON) work as printed
            snippets = readme_snippets()
            assert len(snippets) == 2
            for code in snippets:
                out = run_snippet(code, ep)
                lines = out.splitlines()
                assert lines[0].startswith("found: True"), out
                assert lines[1] == "[0.0, 0.0, 0.0] [1.0, 0.0, 0.0, 0.0]" and len(lines) >= 3, out
        finally:
            rc = stop(proc, timeout_s=10.0)
            out = proc.stdout.read() if proc.stdout else ""
        assert rc == 0, out
        assert "SYNTHETIC" in out and "planner stopped" in out


@pytest.mark.slow
def test_missing_model_fails_at_start_with_a_hint():
    # no router anywhere: the scorer is set up before any session is opened
    r = subprocess.run(python_module("rg_planner", "--model", "no-such-model", "--connect", "tcp/127.0.0.1:9"),
                       check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 3, r.stderr
    assert "--scorer synthetic" in r.stderr


def test_bad_flags_are_usage_errors():
    r = subprocess.run(python_module("rg_planner", "--scorer", "synthetic", "--workers", "0"),
                       check=False, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "workers" in r.stderr
