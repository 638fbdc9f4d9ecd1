"""The sim service over real Zenoh on loopback, seen by a plain zenoh + msgpack client.

A router runs in-process (rg_common.zconfig); the service runs as a subprocess (``python -m
rg_sim``), as it would under ``rg up``. The client part below uses only ``zenoh`` and
``msgpack``: it is what an external user would write.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import math
import time

import msgpack
import pytest
import zenoh

from rg_common.zconfig import make_config

HAND = "simtest"
PREFIX = f"rg/{HAND}"
JOINTS = [f"{f}_{k}" for f in "ABCD" for k in ("base", "pivot", "roller")]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class StateWatcher:
    """Plain-client subscriber: keeps the newest decoded RollerState and counts samples."""

    def __init__(self):
        self.lock = threading.Lock()
        self.latest = None
        self.count = 0
        self.stamps = []

    def __call__(self, sample):
        msg = msgpack.unpackb(sample.payload.to_bytes(), raw=False)
        with self.lock:
            self.latest = msg
            self.count += 1
            self.stamps.append(msg["stamp_s"])

    def wait_for(self, pred, timeout_s: float):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            with self.lock:
                m = self.latest
            if m is not None and pred(m):
                return m
            time.sleep(0.01)
        return None


@pytest.fixture(scope="module")
def stack():
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = zenoh.open(make_config(mode="router", listen=[endpoint]))
    proc = None
    client = None
    subs = []
    try:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            [sys.executable, "-m", "rg_sim", "--hand", HAND, "--connect", endpoint, "--log-level", "WARNING"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"client"')
        cfg.insert_json5("connect/endpoints", f'["{endpoint}"]')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        client = zenoh.open(cfg)
        watcher = StateWatcher()
        subs.append(client.declare_subscriber(f"{PREFIX}/state/rollers", watcher))
        poses = StateWatcher()
        subs.append(client.declare_subscriber(f"{PREFIX}/state/object_pose", poses))
        assert watcher.wait_for(lambda m: True, 20.0) is not None, "no state/rollers from the sim"
        yield {"client": client, "state": watcher, "poses": poses, "proc": proc}
    finally:
        for s in subs:
            s.undeclare()
        if client is not None:
            client.close()
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(5)
        router.close()


def _get(client, key, payload: bytes, timeout_s: float = 10.0):
    replies = list(client.get(key, payload=payload, encoding=zenoh.Encoding("application/msgpack"), timeout=timeout_s))
    assert len(replies) == 1
    return replies[0]


@pytest.mark.slow
def test_state_stream_shape_and_rate(stack):
    w = stack["state"]
    m = w.latest
    assert m["names"] == JOINTS and len(m["position"]) == 12 and len(m["velocity"]) == 12
    with w.lock:
        n0 = w.count
    time.sleep(1.0)
    with w.lock:
        n1, stamps = w.count, list(w.stamps[-50:])
    assert n1 - n0 >= 100, f"{n1 - n0} state samples in 1 s"
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "stamps increase"
    assert abs(stamps[-1] - time.time()) < 1.0, "stamps are epoch seconds near the wall clock"
    assert stack["poses"].latest is not None and stack["poses"].latest["source"] == "sim"


def test_liveliness_token(stack):
    replies = list(stack["client"].liveliness().get(f"{PREFIX}/alive/**", timeout=5.0))
    assert any(str(r.ok.key_expr) == f"{PREFIX}/alive/sim" for r in replies if r.ok is not None)


def test_reset_command_and_follow(stack):
    client, w = stack["client"], stack["state"]
    req = {"object": "cube", "pose": {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}, "seed": 3}
    r = _get(client, f"{PREFIX}/srv/sim/reset", msgpack.packb(req))
    assert r.ok is not None, r.err.payload.to_bytes() if r.err else None
    rep = msgpack.unpackb(r.ok.payload.to_bytes(), raw=False)
    assert rep["ok"] is True
    assert max(abs(x) for x in rep["pose"]["pos_m"]) < 0.005

    # open finger A a little (positive base angle opens it) and turn the palm's pivot
    cmd = {"stamp_s": time.time(), "names": ["A_base", "D_pivot"], "position": [0.2, 0.5]}
    client.put(f"{PREFIX}/cmd/joints", msgpack.packb(cmd))
    ia, ip = JOINTS.index("A_base"), JOINTS.index("D_pivot")
    got = w.wait_for(lambda m: abs(m["position"][ia] - 0.2) < 0.01 and abs(m["position"][ip] - 0.5) < 0.01, 5.0)
    assert got is not None, f"state did not follow: {w.latest['position']}"

    # an out-of-range command is rejected by the codec and never applied
    bad = {"stamp_s": time.time(), "names": ["A_base"], "position": [1.5]}
    client.put(f"{PREFIX}/cmd/joints", msgpack.packb(bad))
    client.put(f"{PREFIX}/cmd/joints", b"\xc1garbage")
    time.sleep(0.3)
    assert abs(w.latest["position"][ia] - 0.2) < 0.01
    assert stack["proc"].poll() is None


def test_invalid_reset_gets_error_reply_and_changes_nothing(stack):
    client, w = stack["client"], stack["state"]
    before = list(w.latest["position"])
    for payload in (msgpack.packb({"object": "teapot", "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [1, 0, 0, 0]}}),
                    msgpack.packb({"object": "cube", "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [2, 0, 0, 0]}}),
                    msgpack.packb({"object": "cube", "pose": {"pos_m": [0.5, 0, 0], "quat_wxyz": [1, 0, 0, 0]}}),
                    b"{not json"):
        r = _get(client, f"{PREFIX}/srv/sim/reset", payload)
        assert r.err is not None
        body = r.err.payload.to_bytes()
        err = msgpack.unpackb(body, raw=False) if not body.startswith(b"{") else __import__("json").loads(body)
        assert err["error"] and err["detail"]
    # a pose the open hand cannot hold (the rectangular prism turned 90 deg about z: its long
    # sides overlap fingers B and C even fully open) is refused by the shared feasibility test
    c = math.cos(math.pi / 4)
    r = _get(client, f"{PREFIX}/srv/sim/reset",
             msgpack.packb({"object": "rectangular", "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [c, 0, 0, c]}}))
    err = msgpack.unpackb(r.err.payload.to_bytes(), raw=False)
    assert err["error"] == "infeasible_pose" and "finger B" in err["detail"], err
    time.sleep(0.1)
    after = w.latest["position"]
    assert max(abs(a - b) for a, b in zip(before, after)) < 0.02
    # JSON in, JSON out
    r = _get(client, f"{PREFIX}/srv/sim/reset?fmt=json",
             b'{"object": "rectangular", "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [1, 0, 0, 0]}}')
    assert r.ok is not None
    assert __import__("json").loads(r.ok.payload.to_bytes())["ok"] is True


def test_sigterm_stops_within_two_seconds(stack):
    proc = stack["proc"]
    assert proc.poll() is None
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(5)
    assert time.monotonic() - t0 < 2.0
    assert rc == 0
