"""Soak: repeated manipulations on a running ``rg up --record`` for a while; resident memory of
every process and every request accounted for.

    uv run python benchmarks/soak.py --minutes 30 --out benchmarks/results/soak.json

Starts ``rg up --record`` (router, recorder, sim, controller, planner) on its own port, then
loops: reset the cube (srv/sim/reset), manipulate it to a goal (srv/manipulate; every
``--planner-every``-th with the planner), alternating +/-30 deg about z. Every reply (ok or
err) is counted; a request with no reply within its timeout is *lost*. RSS (VmRSS) of each
process is sampled every ``--sample-s``; growth is measured from the end of the warm-up
(``--warmup-min``) to the end. Exit code 1 when a request was lost, a process died or any
RSS grew by more than ``--max-growth`` (5 %).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from rg_common import codec, keys
from rg_common.geometry import Pose, quat_from_rotvec
from rg_common.messages import ManipulateReply, ManipulateRequest, ResetReply, ResetRequest
from rg_common.zconfig import make_config

STARTED = re.compile(r"started (\w+) \(pid (\d+)\)")


def rss_kib(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except FileNotFoundError:
        return None
    return None


def ask(session: zenoh.Session, key: str, req, reply_cls, timeout_s: float):
    """('ok', reply) | ('err', text) | ('lost', None)."""
    replies = list(session.get(key, payload=codec.encode(req), encoding=codec.MSGPACK_ENCODING, timeout=timeout_s))
    if not replies:
        return "lost", None
    r = replies[0]
    if r.ok is not None:
        return "ok", codec.decode(reply_cls, r.ok.payload.to_bytes())
    text = r.err.payload.to_bytes().decode(errors="replace")
    return ("lost", text) if "Timeout" in text else ("err", text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--warmup-min", type=float, default=3.0)
    p.add_argument("--port", type=int, default=17460)
    p.add_argument("--sample-s", type=float, default=15.0)
    p.add_argument("--planner-every", type=int, default=5)
    p.add_argument("--max-growth", type=float, default=0.05)
    p.add_argument("--record", default="/tmp/rg-soak.rrd")
    p.add_argument("--out", default="benchmarks/results/soak.json")
    args = p.parse_args(argv)
    ep = f"tcp/127.0.0.1:{args.port}"
    up = subprocess.Popen([sys.executable, "-m", "rg_stack", "up", "--listen", ep, "--record", args.record, "--log-level", "WARNING"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    pids: dict[str, int] = {}
    log_lines: list[str] = []
    alive = threading.Event()

    def reader() -> None:
        for line in up.stdout:
            log_lines.append(line)
            if m := STARTED.search(line):
                pids[m.group(1)] = int(m.group(2))
            if "all services alive" in line:
                alive.set()

    threading.Thread(target=reader, daemon=True).start()
    if not alive.wait(120):
        up.terminate()
        print("".join(log_lines), file=sys.stderr)
        return 1
    counts = {"reset": {"ok": 0, "err": 0, "lost": 0}, "manipulate": {"ok": 0, "err": 0, "lost": 0}}
    successes, durations = 0, []
    samples: list[dict] = []
    t0 = time.monotonic()
    end = t0 + 60 * args.minutes
    next_sample = t0
    i = 0
    with zenoh.open(make_config(connect=[ep])) as s:
        while time.monotonic() < end and up.poll() is None:
            now = time.monotonic()
            if now >= next_sample:
                samples.append({"t_s": round(now - t0, 1), "rss_kib": {n: rss_kib(pid) for n, pid in pids.items()}})
                next_sample += args.sample_s
            kind, _ = ask(s, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity(), seed=i), ResetReply, 30.0)
            counts["reset"][kind] += 1
            sign = 1.0 if i % 2 == 0 else -1.0
            goal = Pose((0.0, 0.0, 0.0), tuple(quat_from_rotvec(np.array([0.0, 0.0, sign * np.radians(30.0)]))))
            req = ManipulateRequest("cube", goal, use_planner=(i % args.planner_every == 0), timeout_s=30.0)
            t = time.monotonic()
            kind, rep = ask(s, keys.srv_manipulate(), req, ManipulateReply, 45.0)
            durations.append(time.monotonic() - t)
            counts["manipulate"][kind] += 1
            successes += int(kind == "ok" and rep.success)
            i += 1
        samples.append({"t_s": round(time.monotonic() - t0, 1), "rss_kib": {n: rss_kib(pid) for n, pid in pids.items()}})
    died = [n for n, pid in pids.items() if rss_kib(pid) is None]
    up.terminate()
    up.wait(30)
    warm = next(x for x in samples if x["t_s"] >= 60 * args.warmup_min) if any(x["t_s"] >= 60 * args.warmup_min for x in samples) else samples[0]
    last = samples[-1]
    growth = {n: (last["rss_kib"][n] - warm["rss_kib"][n]) / warm["rss_kib"][n]
              for n in pids if warm["rss_kib"].get(n) and last["rss_kib"].get(n)}
    lost = counts["reset"]["lost"] + counts["manipulate"]["lost"]
    result = {
        "command": "uv run python benchmarks/soak.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "minutes": round((time.monotonic() - t0) / 60, 2), "manipulations": i, "successes": successes,
        "requests": counts, "lost_requests": lost, "died": died,
        "manipulate_s_median": round(float(np.median(durations)), 3) if durations else None,
        "rss_kib_after_warmup": warm["rss_kib"], "rss_kib_end": last["rss_kib"], "warmup_t_s": warm["t_s"],
        "rss_growth": {n: round(g, 4) for n, g in growth.items()},
        "rss_kib_max": {n: max(x["rss_kib"].get(n) or 0 for x in samples) for n in pids},
        "max_growth_allowed": args.max_growth, "samples": samples,
    }
    result["pass"] = lost == 0 and not died and all(g < args.max_growth for g in growth.values())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=1))
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
