"""Encode and decode time per message (MessagePack and JSON) through ``rg_common.codec``.

    uv run python benchmarks/bench_messages.py [--label new] [--seconds 0.5]

Messages: RollerState (12 joints, with effort), ObjectPose, JointCommand (12 joints) and a
PlanRequest with a 1024-point cloud. Each time is the median over 5 rounds of the mean time
per call in a round of about ``--seconds`` seconds. The results of each ``--label`` (``old``:
the hand-written codecs of commit 41ae619; ``new``: the msgspec Structs) are kept side by side
in ``benchmarks/results/bench_messages.json`` and printed as a table. To measure the old
implementation again on the same machine, put its library ahead of the installed one:

    git archive 41ae619 shared/src/rg_common | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old/shared/src uv run python benchmarks/bench_messages.py --label old
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from rg_common import codec
from rg_common import messages as m
from rg_common.geometry import Pose
from rg_common.hand import JOINT_NAMES

RESULTS = Path(__file__).resolve().parent / "results" / "bench_messages.json"
ROUNDS = 5


def examples() -> dict[str, object]:
    pose = Pose.of((0.001, -0.002, 0.003), (0.9, 0.1, -0.2, 0.3))
    pts = np.random.default_rng(0).uniform(-0.03, 0.03, size=(1024, 3))
    return {
        "RollerState": m.RollerState(1.7e9, tuple(math.sin(j) for j in range(12)), tuple(0.1 * j for j in range(12)),
                                     effort=tuple(0.01 * j for j in range(12))),
        "ObjectPose": m.ObjectPose(1.7e9, pose, "sim_truth"),
        "JointCommand": m.JointCommand(1.7e9, JOINT_NAMES, (0.0,) * 12),
        "PlanRequest(1024 points)": m.PlanRequest(Pose.identity(), pose, points=pts, seed=3),
    }


def per_call_us(fn, seconds: float) -> float:
    """Median over rounds of the mean time of one call, in microseconds."""
    n = 1
    while True:  # calibrate the number of calls per round
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > seconds / 10:
            break
        n *= 4
    calls = max(1, int(n * seconds / dt))
    times = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(times)


def measure(seconds: float) -> dict[str, dict[str, float]]:
    out = {}
    for name, msg in examples().items():
        cls = type(msg)
        packed, js = codec.encode(msg), codec.encode_json(msg)
        out[name] = {
            "encode_us": per_call_us(lambda: codec.encode(msg), seconds),
            "decode_us": per_call_us(lambda: codec.decode(cls, packed), seconds),
            "encode_json_us": per_call_us(lambda: codec.encode_json(msg), seconds),
            "decode_json_us": per_call_us(lambda: codec.decode(cls, js), seconds),
            "bytes": len(packed),
        }
    return out


def table(results: dict) -> str:
    labels = [k for k in results if k != "machine"]
    cols = ["encode_us", "decode_us", "encode_json_us", "decode_json_us"]
    lines = [f"{'message':<26}{'label':<6}" + "".join(f"{c:>16}" for c in cols) + f"{'bytes':>8}"]
    names = list(results[labels[0]]["messages"]) if labels else []
    for name in names:
        for lab in labels:
            r = results[lab]["messages"].get(name)
            if r:
                lines.append(f"{name:<26}{lab:<6}" + "".join(f"{r[c]:>16.2f}" for c in cols) + f"{r['bytes']:>8}")
        if {"old", "new"} <= set(labels) and name in results["new"]["messages"]:
            o, n = results["old"]["messages"][name], results["new"]["messages"][name]
            lines.append(f"{'':<26}{'x':<6}" + "".join(f"{o[c] / n[c]:>15.1f}x" for c in cols))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--label", default="new", help="name of this implementation in the results file (old, new)")
    p.add_argument("--seconds", type=float, default=0.5, help="length of one timing round per case")
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args(argv)
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    results["machine"] = {"python": platform.python_version(), "cpu": platform.processor() or platform.machine()}
    results[args.label] = {"measured": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "messages": measure(args.seconds)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(table(results))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
