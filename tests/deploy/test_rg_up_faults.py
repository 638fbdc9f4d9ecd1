"""``rg up`` under faults: its children die with it even under SIGKILL; a taken port is refused
clearly before anything starts."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys

import pytest

from rg_stack.launcher import endpoint_taken
from tests.zenoh_helpers import ALL_ALIVE, endpoint, free_port, python_module, spawn, stop, wait_for, read_until


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.slow
def test_children_of_rg_up_die_with_it_under_sigkill():
    ep = endpoint(free_port())
    up = spawn(python_module("rg_stack", "up", "--only", "sim", "--listen", ep, "--log-level", "WARNING"))
    try:
        lines = read_until(up, ALL_ALIVE, 60)
        pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", "".join(lines))]
        assert len(pids) == 2, "".join(lines)  # router + sim, each in its own session
        assert endpoint_taken(ep)
        os.kill(up.pid, signal.SIGKILL)  # the launcher only, not its children's sessions
        up.wait()
        assert wait_for(lambda: all(_gone(p) for p in pids), 3.0), [p for p in pids if not _gone(p)]
        assert wait_for(lambda: endpoint_taken(ep) is None, 3.0), "the router's port is still taken"
    finally:
        stop(up)


@pytest.mark.slow
def test_rg_up_refuses_a_taken_port_before_starting_anything():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        out = subprocess.run(python_module("rg_stack", "up", "--only", "sim", "--listen", f"tcp/127.0.0.1:{port}"),
                             capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert f"port {port} on 127.0.0.1 is already in use" in out.stderr
    assert "started" not in out.stdout


def test_endpoint_taken_sees_only_listening_sockets():
    port = free_port()
    assert endpoint_taken(f"tcp/127.0.0.1:{port}") is None
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", port))
        sock.listen()
        assert "already in use" in endpoint_taken(f"tls/localhost:{port}")
    assert endpoint_taken("udp/127.0.0.1:1") is None  # not a stream endpoint: zenoh reports its own errors
    assert "cannot resolve" in endpoint_taken("tcp/no-such-host.invalid:7447")


def test_deathsig_wrapper_refuses_bad_arguments_and_execs_the_command():
    bad = subprocess.run([sys.executable, "-m", "rg_stack.deathsig", "9"], capture_output=True, text=True)
    assert bad.returncode == 2 and "usage" in bad.stderr
    # the exec'd process keeps the parent-death signal (prctl PR_GET_PDEATHSIG via ctypes below)
    probe = subprocess.run([sys.executable, "-m", "rg_stack.deathsig", "15", str(os.getpid()), "--", sys.executable, "-c",
                            "import ctypes; v = ctypes.c_int(); ctypes.CDLL(None).prctl(2, ctypes.byref(v), 0, 0, 0); print(v.value)"],
                           capture_output=True, text=True)
    assert probe.stdout.strip() == "15", probe
    wrong_parent = subprocess.run([sys.executable, "-m", "rg_stack.deathsig", "9", "1", "--", "true"], capture_output=True)
    assert wrong_parent.returncode == 1  # the parent it was meant for is gone: never exec
