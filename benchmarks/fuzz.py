"""Fuzz every subscribed key and every queryable of a running stack with random and mutated
payloads; count crashes and unanswered queries.

    uv run python benchmarks/fuzz.py --per-key 10000 --out benchmarks/results/fuzz.json

Starts its own stack (rg-router, sim, controller, planner, recorder, tracker ``--source
tags-imu``) on a free port with a stack key, then, per target:

* subscribed keys (puts): ``cmd/joints``, ``cmd/stop`` (sim, controller), ``state/rollers``,
  ``state/object_pose`` (controller), ``state/camera/image``, ``state/imu`` (tracker),
  ``state/sim/object_pose_truth`` and the event keys (recorder, which subscribes to all);
* queryables: ``srv/plan`` (planner), ``srv/manipulate``, ``srv/manipulate/cancel``
  (controller), ``srv/sim/reset`` (sim). While ``srv/manipulate`` and ``srv/sim/reset`` are
  fuzzed the e-stop is engaged, so that a mutation that happens to be a valid request is
  answered (``estopped``) instead of moving the hand for up to an hour.

Payloads (``payloads()``): random bytes, a valid message's msgpack with bytes flipped,
inserted, deleted or truncated, the valid map with a field replaced by a value of another
type or range (None, NaN, inf, huge ints, long strings, nested lists, wrong lengths), and JSON
renderings of those maps. Every query must get a reply (ok or err) within ``--query-timeout-s``;
every service must still run and hold its liveliness token at the end, and answer a valid
request. Exit code 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import msgpack
import zenoh

from rg_common import keys, trust
from rg_common.hand import JOINT_NAMES
from rg_common.zconfig import make_config

POSE = {"pos_m": [0.001, 0.0, -0.002], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
TEMPLATES: dict[str, dict] = {
    "cmd/joints": {"stamp_s": 1.0, "names": list(JOINT_NAMES[:3]), "position": [0.0, 0.1, 0.0]},
    "cmd/stop": {"stamp_s": 1.0, "action": "stop", "reason": "fuzz"},
    "state/rollers": {"stamp_s": 1.0, "names": list(JOINT_NAMES), "position": [0.0] * 12, "velocity": [0.0] * 12},
    "state/object_pose": {"stamp_s": 1.0, "pose": POSE, "source": "fuzz"},
    "state/sim/object_pose_truth": {"stamp_s": 1.0, "pose": POSE, "source": "fuzz"},
    "state/camera/image": {"stamp_s": 1.0, "frame": 1, "width": 64, "height": 48, "fx": 50.0, "fy": 50.0, "cx": 32.0,
                           "cy": 24.0, "data": b"\xff\xd8\xff\xe0" + bytes(60), "encoding": "jpeg"},
    "state/imu": {"stamp_s": 1.0, "gyro_rad_s": [0.0, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]},
    "event/controller/progress": {"stamp_s": 1.0, "phase": "start", "waypoint_index": 0, "waypoint_count": 1, "pos_error_m": 0.0,
                                  "orientation_error": 0.0, "steps": 0},
    "event/planner/plan": {"stamp_s": 1.0, "found": True, "waypoints": [POSE], "tree_pos_m": [[0, 0, 0]], "tree_parent": [-1]},
    "event/fuzz/log": {"stamp_s": 1.0, "level": "info", "text": "fuzz"},
}
QUERY_TEMPLATES: dict[str, dict] = {
    "srv/plan": {"object": "cube", "start": POSE, "goal": POSE, "max_iterations": 20, "timeout_s": 0.2},
    "srv/manipulate/cancel": {"reason": "fuzz"},
    "srv/manipulate": {"object": "cube", "goal": POSE, "use_planner": False, "timeout_s": 0.05},
    "srv/sim/reset": {"object": "cube", "pose": POSE, "seed": 1},
}
ESTOP_DURING = {"srv/manipulate", "srv/sim/reset"}
ODD_VALUES = [None, True, 0, -1, 2**63, -(2**64), 1e308, -1e308, math.nan, math.inf, -math.inf, "", "x" * 5000,
              [], [1.0] * 3, [[1.0, 2.0]] * 3, {}, {"a": 1}, b"\x00\x01", [math.nan] * 12, list(range(10000))]


def _mutate_value(rng: random.Random, v):
    r = rng.random()
    if r < 0.5:
        return rng.choice(ODD_VALUES)
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return v * rng.choice([-1, 0, 1e6, 1e-9, 10**30]) if r < 0.8 else rng.uniform(-1e9, 1e9)
    if isinstance(v, list):
        return v[: rng.randrange(len(v) + 1)] if r < 0.75 else v + v
    if isinstance(v, dict):
        k = rng.choice(list(v)) if v else "k"
        return {**v, k: rng.choice(ODD_VALUES)}
    return rng.choice(ODD_VALUES)


def payloads(template: dict, n: int, seed: int) -> Iterator[bytes]:
    """``n`` random and mutated payloads derived from ``template`` (deterministic per seed)."""
    rng = random.Random(seed)
    valid = msgpack.packb(template, use_bin_type=True)
    for i in range(n):
        kind = i % 6
        if kind == 0:  # random bytes
            yield rng.randbytes(rng.randrange(0, 512))
        elif kind == 1:  # flipped bytes
            b = bytearray(valid)
            for _ in range(rng.randrange(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            yield bytes(b)
        elif kind == 2:  # inserted / deleted / truncated
            b = bytearray(valid)
            op = rng.randrange(3)
            pos = rng.randrange(len(b))
            if op == 0:
                b[pos:pos] = rng.randbytes(rng.randrange(1, 16))
            elif op == 1:
                del b[pos:pos + rng.randrange(1, 16)]
            else:
                del b[pos:]
            yield bytes(b)
        else:  # a field replaced (msgpack), or a JSON rendering (the services accept JSON)
            m = dict(template)
            for _ in range(rng.randrange(1, 3)):
                k = rng.choice(list(m) + ["schema", "extra"])
                m[k] = _mutate_value(rng, m.get(k))
            if kind == 5:
                try:
                    yield json.dumps(m, default=lambda o: o.hex() if isinstance(o, bytes) else str(o)).encode()
                    continue
                except (ValueError, OverflowError):
                    pass
            try:
                yield msgpack.packb(m, use_bin_type=True)
            except (OverflowError, ValueError, TypeError):
                yield valid[: rng.randrange(len(valid))]


SERVICES = {
    "sim": ("rg_sim", "--rate-factor", "1.0"),
    "controller": ("rg_controller",),
    "planner": ("rg_planner",),
    "recorder": ("rg_recorder", "--out", "{tmp}/fuzz.rrd"),
    "tracker": ("rg_tracker", "--source", "tags-imu"),
}


class FuzzStack:
    def __init__(self, port: int, services: dict = SERVICES):
        self.ep = f"tcp/127.0.0.1:{port}"
        env = dict(os.environ, **{trust.ENV_KEY: trust.new_key().hex()})
        self.tmp = tempfile.mkdtemp(prefix="rg-fuzz-")
        self.procs = {"router": self._spawn(["rg_stack.router", "--listen", self.ep], env)}
        for name, (mod, *extra) in services.items():
            self.procs[name] = self._spawn([mod, "--connect", self.ep, *(a.format(tmp=self.tmp) for a in extra)], env)
        self.services = list(services)

    @staticmethod
    def _spawn(args: list[str], env: dict) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", *args, "--log-level", "ERROR"], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, start_new_session=True)

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        shutil.rmtree(self.tmp, ignore_errors=True)


def tokens(s: zenoh.Session) -> set[str]:
    return {keys.service_of_alive_key(str(r.ok.key_expr)) for r in s.liveliness().get(keys.alive_all(), timeout=2.0) if r.ok}


def fuzz_puts(s: zenoh.Session, per_key: int, rate_hz: float, seed: int) -> dict[str, int]:
    sent = {}
    for i, (suffix, template) in enumerate(TEMPLATES.items()):
        key = f"{keys.root()}/{suffix}"
        pub = s.declare_publisher(key)
        n = 0
        t0 = time.monotonic()
        for payload in payloads(template, per_key, seed + i):
            pub.put(payload)
            n += 1
            due = t0 + n / rate_hz
            if (wait := due - time.monotonic()) > 0:
                time.sleep(wait)
        pub.undeclare()
        sent[suffix] = n
    return sent


def fuzz_queries(s: zenoh.Session, per_key: int, in_flight: int, timeout_s: float, seed: int) -> dict[str, dict[str, int]]:
    out = {}
    for i, (suffix, template) in enumerate(QUERY_TEMPLATES.items()):
        key = f"{keys.root()}/{suffix}"
        if suffix in ESTOP_DURING:
            s.put(keys.cmd_stop(), msgpack.packb({"stamp_s": time.time(), "action": "stop", "reason": "fuzz"}))
            time.sleep(0.3)
        counts = {"sent": 0, "ok": 0, "err": 0, "unanswered": 0}
        lock = threading.Lock()
        slots = threading.Semaphore(in_flight)

        def on_reply(reply, box):
            box.append(reply.ok is not None or "Timeout" not in reply.err.payload.to_bytes().decode(errors="replace"))
            with lock:
                if reply.ok is not None:
                    counts["ok"] += 1
                elif box[-1]:
                    counts["err"] += 1

        def on_done(box):
            with lock:
                if not any(box):
                    counts["unanswered"] += 1
            slots.release()

        for payload in payloads(template, per_key, seed + 100 + i):
            slots.acquire()
            box: list = []
            s.get(key, zenoh.handlers.Callback(lambda r, b=box: on_reply(r, b), lambda b=box: on_done(b)), payload=payload,
                  timeout=timeout_s)
            counts["sent"] += 1
        for _ in range(in_flight):  # wait for the last ones
            slots.acquire()
        if suffix in ESTOP_DURING:
            s.put(keys.cmd_stop(), msgpack.packb({"stamp_s": time.time(), "action": "resume", "reason": "fuzz"}))
            time.sleep(0.3)
        out[suffix] = counts
    return out


def sane(s: zenoh.Session) -> dict[str, bool]:
    """Each queryable still answers a valid request with a valid reply."""
    s.put(keys.cmd_stop(), msgpack.packb({"stamp_s": time.time(), "action": "resume", "reason": "fuzz"}))
    time.sleep(0.3)
    res = {}
    for suffix, req, t in (("srv/sim/reset", {"object": "cube", "pose": POSE}, 30.0),
                           ("srv/plan", QUERY_TEMPLATES["srv/plan"], 30.0),
                           ("srv/manipulate", {"object": "cube", "goal": POSE, "use_planner": False, "timeout_s": 2.0}, 30.0),
                           ("srv/manipulate/cancel", {}, 10.0)):
        replies = list(s.get(f"{keys.root()}/{suffix}", payload=msgpack.packb(req), timeout=t))
        res[suffix] = bool(replies) and replies[0].ok is not None
    return res


def run(per_key: int, port: int, rate_hz: float = 4000.0, in_flight: int = 16, timeout_s: float = 30.0, seed: int = 0,
        services: dict = SERVICES) -> dict:
    st = FuzzStack(port, services)
    try:
        with zenoh.open(make_config(connect=[st.ep])) as s:
            deadline = time.monotonic() + 120
            while set(st.services) - tokens(s) and time.monotonic() < deadline:
                time.sleep(0.5)
            missing = sorted(set(st.services) - tokens(s))
            if missing:
                raise RuntimeError(f"not alive: {missing}; dead: {st.dead()}")
            t0 = time.monotonic()
            puts = fuzz_puts(s, per_key, rate_hz, seed)
            queries = fuzz_queries(s, per_key, in_flight, timeout_s, seed)
            time.sleep(1.0)
            alive_after = tokens(s)
            sanity = sane(s)
            elapsed = time.monotonic() - t0
        dead = st.dead()
    finally:
        st.close()
    crashes = {n: c for n, c in dead.items()}
    result = {
        "per_key": per_key, "seed": seed, "elapsed_s": round(elapsed, 1), "puts": puts, "queries": queries,
        "crashes": crashes, "tokens_missing_after": sorted(set(services) - alive_after), "valid_request_after": sanity,
        "unanswered": sum(q["unanswered"] for q in queries.values()),
    }
    result["pass"] = (not crashes and not result["tokens_missing_after"] and result["unanswered"] == 0 and all(sanity.values()))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--per-key", type=int, default=10000)
    p.add_argument("--port", type=int, default=17470)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    result = run(a.per_key, a.port, seed=a.seed)
    result["command"] = "uv run python benchmarks/fuzz.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = json.dumps(result, indent=1)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
