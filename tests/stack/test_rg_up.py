"""``rg up`` as a user runs it: real processes, the default router port, an outside client."""

from __future__ import annotations

import pytest
import os
import re
import subprocess
import sys
import time

from rg_stack.launcher import plan_stack
from tests.zenoh_helpers import ALL_ALIVE, CLIENTS, python_module, spawn, stop, wait_for, read_until

DEFAULT_EP = "tcp/127.0.0.1:7447"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for our purposes
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.slow
def test_rg_up_tokens_seen_by_outside_client_and_sigterm_leaves_nothing_behind():
    up = spawn(python_module("rg_stack", "up", "--only", "tracker"))
    try:
        lines = read_until(up, ALL_ALIVE, 60)
        assert any(ALL_ALIVE in ln for ln in lines), "".join(lines)
        pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", "".join(lines))]
        assert len(pids) == 2  # router + tracker
        out = subprocess.run([sys.executable, str(CLIENTS / "plain_client.py"), DEFAULT_EP, "tokens", "rg/rg3/alive/*"],
                             capture_output=True, text=True, timeout=30)
        assert "rg/rg3/alive/tracker" in out.stdout.split(), out
        t0 = time.monotonic()
        code = stop(up, timeout_s=5.0)
        assert code == 0, "".join(lines) + up.stdout.read()
        assert wait_for(lambda: not any(_pid_alive(p) for p in pids), max(0.0, 5.0 - (time.monotonic() - t0)))
        assert time.monotonic() - t0 < 5.0
    finally:
        stop(up)


@pytest.mark.slow
def test_rg_up_stops_everything_when_a_service_dies():
    # hand_io finds no hand on the default ports and gives up after its start timeout (exit
    # code 3): the stack must stop, not restart it
    up = subprocess.run(python_module("rg_stack", "up", "--only", "hand_io", "--listen", "tcp/127.0.0.1:17447"),
                        capture_output=True, text=True, timeout=60)
    assert up.returncode == 1
    assert "hand_io exited with code 3" in up.stderr


def test_stack_plan():
    plan = plan_stack(backend="sim", record="x.rrd", endpoint=DEFAULT_EP, python="py")
    assert plan.names == ["router", "recorder", "sim", "controller", "planner"]
    rec = plan.processes[1]
    assert rec.argv[-2:] == ("--out", "x.rrd")
    assert all("--connect" in p.argv for p in plan.processes[1:])
    assert plan_stack(only=["sim"], python="py").names == ["router", "sim"]
    assert plan_stack(backend="hardware", python="py").names == ["router", "hand_io", "tracker", "controller", "planner"]


def test_tracking_tags_imu_plan():
    plan = plan_stack(tracking="tags-imu", python="py")
    assert plan.names == ["router", "sim", "tracker", "controller", "planner"]
    argv = {p.name: p.argv for p in plan.processes}
    assert argv["sim"][-2:] == ("--tracking", "tags-imu") and argv["tracker"][-2:] == ("--source", "tags-imu")
    assert plan_stack(tracking="tags-imu", backend="hardware", python="py").names.count("tracker") == 1
    with pytest.raises(ValueError):
        plan_stack(tracking="magic")
