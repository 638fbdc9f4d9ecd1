"""Planner answer time through Zenoh: `uv run python benchmarks/bench_planner.py [--scorer synthetic]`.

Starts a Zenoh router in this process and the planner service as a subprocess (as `rg up` runs
it: `python -m rg_planner --scorer ... --connect ...`), then asks `srv/plan` for a 90 degree
reorientation of the cube about z (identity -> 90 deg about z, same position), one query at a time
(or `--parallel K` at once), each with its own seed, and prints the client-side answer time
(query sent -> reply decoded: queueing, planning, both Zenoh hops) and the planner's own
`planning_time_s`: median, p95, min, max, plus how many paths were found and their length.
With one query in flight it also reports the planner process's CPU time per query (user +
system, from /proc), which a loaded machine does not inflate as it does wall time.
`--json PATH` also writes them (with the machine's load average before and after) to PATH.
"""

from __future__ import annotations

import argparse
import json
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


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux ``/proc``): what a query cost the
    planner whatever else the machine runs (its wall time grows with the load, this does not)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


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
    p.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    p.add_argument("--label", default="", help="a name for this run in the JSON (e.g. before/after)")
    args = p.parse_args(argv)
    load_before = os.getloadavg()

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
            answer_s, planning_s, cpu_s, edges, found = [], [], [], [], 0
            seed = 0
            while seed < args.queries:
                batch = range(seed, min(seed + args.parallel, args.queries))
                t0 = time.perf_counter()
                c0 = cpu_seconds(proc.pid)
                pending = [(time.perf_counter(), client.get(key, payload=request(s), timeout=QUERY_TIMEOUT_S)) for s in batch]
                for t_sent, h in pending:
                    reply = collect(h)
                    answer_s.append(time.perf_counter() - (t_sent if args.parallel == 1 else t0))
                    if reply is not None:
                        planning_s.append(reply["planning_time_s"])
                        if reply["found"]:
                            found += 1
                            edges.append(len(reply["waypoints"]) - 1)
                if args.parallel == 1:
                    cpu_s.append(cpu_seconds(proc.pid) - c0)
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
    if cpu_s:
        print(f"  planner CPU time     : {stats(cpu_s)}   (clock ticks of {1e3 / os.sysconf('SC_CLK_TCK'):.0f} ms)")
    print(f"  found {found}/{args.queries}" + (f", edges median {np.median(edges):.0f} (min {min(edges)}, max {max(edges)})"
                                             if edges else ""))
    if args.json:
        def summary(xs: list[float]) -> dict:
            a = np.asarray(xs)
            return {"median_s": float(np.median(a)), "p95_s": float(np.percentile(a, 95)),
                    "min_s": float(a.min()), "max_s": float(a.max())} if a.size else {}
        with open(args.json, "w") as f:
            json.dump({"label": args.label, "scorer": args.scorer, "queries": args.queries,
                       "parallel": args.parallel, "service_args": args.service_args,
                       "answer": summary(answer_s), "planning_time": summary(planning_s),
                       "planner_cpu": summary(cpu_s),
                       "found": found, "edges_median": float(np.median(edges)) if edges else None,
                       "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
                       "cpus": os.cpu_count()}, f, indent=1)
    return 0 if found == args.queries else 1


if __name__ == "__main__":
    raise SystemExit(main())
