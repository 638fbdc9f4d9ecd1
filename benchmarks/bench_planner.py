"""Planner answer time through Zenoh: `uv run python benchmarks/bench_planner.py [--scorer synthetic]`.

Starts a Zenoh router in this process and the planner service as a subprocess (as `rg up` runs
it: `python -m rg_planner --scorer ... --connect ...`), then asks `srv/plan` for a 90 degree
reorientation of the cube about z (identity -> 90 deg about z, same position), one query at a time
(or `--parallel K` at once), each with its own seed, and prints the client-side answer time
(query sent -> reply decoded: queueing, planning, both Zenoh hops) and the planner's own
`planning_time_s`: median, p95, min, max, plus how many paths were found and their length.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import signal
import socket
import subprocess
import sys
import time

import msgpack
import numpy as np
import zenoh
from rg_common import keys
from rg_common.zconfig import make_config

HAND = "bench"
START_TIMEOUT_S = 120.0
QUERY_TIMEOUT_S = 60.0
IDENTITY = {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
QUARTER_TURN_Z = {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def request(seed: int) -> bytes:
    return msgpack.packb({"object": "cube", "start": IDENTITY, "goal": QUARTER_TURN_Z, "seed": seed,
                          "max_iterations": 500, "timeout_s": 5.0})


def collect(handler) -> dict | None:
    for r in handler:
        if r.ok is not None:
            return msgpack.unpackb(r.ok.payload.to_bytes(), raw=False)
        print(f"error reply: {r.err.payload.to_bytes()[:300]!r}", file=sys.stderr)
    return None


def wait_serving(s: zenoh.Session, key: str, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            out = proc.stdout.read() if proc.stdout else ""
            raise SystemExit(f"the planner exited with code {proc.returncode}:\n{out}")
        if list(s.get(key, payload=b"\xc1", timeout=1.0)):
            return
        time.sleep(0.1)
    raise SystemExit("the planner did not come up")


def stats(xs: list[float]) -> str:
    a = np.asarray(xs) * 1e3
    return (f"median {np.median(a):8.2f} ms   p95 {np.percentile(a, 95):8.2f} ms   "
            f"min {a.min():8.2f} ms   max {a.max():8.2f} ms")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scorer", choices=("learned", "synthetic"), default="learned",
                   help="the planner's scorer, as the service would use it (default: %(default)s)")
    p.add_argument("-n", "--queries", type=int, default=50, help="measured queries (default: %(default)s)")
    p.add_argument("--warmup", type=int, default=3, help="unmeasured queries first (default: %(default)s)")
    p.add_argument("--parallel", type=int, default=1, help="queries in flight at once (default: %(default)s)")
    p.add_argument("--service-args", default="", help="more rg-planner flags, e.g. --service-args='--workers 4 --no-robust' (mind the =)")
    args = p.parse_args(argv)

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    key = keys.srv_plan(HAND)
    cmd = [sys.executable, "-m", "rg_planner", "--scorer", args.scorer, "--hand", HAND, "--connect", ep,
           "--log-level", "WARNING", *shlex.split(args.service_args)]
    router = zenoh.open(make_config(mode="router", listen=[ep]))
    try:
        client = zenoh.open(make_config(connect=[ep]))
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            wait_serving(client, key, proc)
            for i in range(args.warmup):
                collect(client.get(key, payload=request(10_000 + i), timeout=QUERY_TIMEOUT_S))
            answer_s, planning_s, edges, found = [], [], [], 0
            seed = 0
            while seed < args.queries:
                batch = range(seed, min(seed + args.parallel, args.queries))
                t0 = time.perf_counter()
                pending = [(time.perf_counter(), client.get(key, payload=request(s), timeout=QUERY_TIMEOUT_S)) for s in batch]
                for t_sent, h in pending:
                    reply = collect(h)
                    answer_s.append(time.perf_counter() - (t_sent if args.parallel == 1 else t0))
                    if reply is not None:
                        planning_s.append(reply["planning_time_s"])
                        if reply["found"]:
                            found += 1
                            edges.append(len(reply["waypoints"]) - 1)
                seed += len(batch)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
            client.close()
    finally:
        router.close()

    print(f"planner bench: cube, 90 deg about z, scorer {args.scorer}, {args.queries} queries, parallel {args.parallel}"
          f"{', service args ' + args.service_args if args.service_args else ''}")
    print(f"  answer time (client) : {stats(answer_s)}")
    if planning_s:
        print(f"  planning_time_s      : {stats(planning_s)}")
    print(f"  found {found}/{args.queries}" + (f", edges median {np.median(edges):.0f} (min {min(edges)}, max {max(edges)})"
                                             if edges else ""))
    return 0 if found == args.queries else 1


if __name__ == "__main__":
    raise SystemExit(main())
