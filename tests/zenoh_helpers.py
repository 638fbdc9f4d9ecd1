"""Helpers for tests that run real Zenoh sessions on loopback (multicast scouting off)."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import zenoh

from rg_common.zconfig import make_config

REPO = Path(__file__).resolve().parent.parent
CLIENTS = Path(__file__).resolve().parent / "clients"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


@contextlib.contextmanager
def router(port: int | None = None) -> Iterator[str]:
    """An in-process router; yields its endpoint."""
    port = port or free_port()
    s = zenoh.open(make_config(mode="router", listen=[endpoint(port)]))
    try:
        yield endpoint(port)
    finally:
        s.close()


@contextlib.contextmanager
def client(ep: str) -> Iterator[zenoh.Session]:
    s = zenoh.open(make_config(connect=[ep]))
    try:
        yield s
    finally:
        s.close()


def wait_for(cond: Callable[[], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(poll_s)
    return cond()


def spawn(argv: Sequence[str], **kw) -> subprocess.Popen:
    """A subprocess in its own session (so signals reach only it), output captured."""
    return subprocess.Popen(list(argv), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True, **kw)


def read_until(proc: subprocess.Popen, text: str, timeout_s: float) -> list[str]:
    """The lines ``proc`` (started by :func:`spawn`) prints until one contains ``text``, it ends
    or ``timeout_s`` passes (checked between lines: a silent process blocks the read)."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            break
    return lines


ALL_ALIVE = "all services alive"
"""What ``rg up`` prints once every service's liveliness token is seen."""


def python_module(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> int:
    """SIGTERM, then SIGKILL after timeout; returns the exit code."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


class Liveliness:
    """Tracks liveliness tokens under a key with (PUT, DELETE) times."""

    def __init__(self, session: zenoh.Session, key: str):
        self.present: dict[str, float] = {}
        self.gone: dict[str, float] = {}
        self._sub = session.liveliness().declare_subscriber(key, self._cb, history=True)

    def _cb(self, sample: zenoh.Sample) -> None:
        k = str(sample.key_expr)
        if sample.kind == zenoh.SampleKind.PUT:
            self.present[k] = time.monotonic()
            self.gone.pop(k, None)
        else:
            self.present.pop(k, None)
            self.gone[k] = time.monotonic()

    def close(self) -> None:
        self._sub.undeclare()
