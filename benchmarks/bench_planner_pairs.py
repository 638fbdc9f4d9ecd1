"""Planner on random start/goal pairs with a shipped model (no Zenoh): success rate, path length,
planning time per object.

    uv run python benchmarks/bench_planner_pairs.py [--model unified] [--pairs 50] [--objects ...] [--out FILE.json]

Pairs: positions uniform in the workspace box, orientations uniform in SO(3) (seeded). The
planner runs with its defaults (``PlannerConfig``: K = 500, 10 restarts, robust edges, 5 s
timeout) unless flags say otherwise; torch uses one thread, as the planner service does.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from rg_common import hand
from rg_common.geometry import Pose, random_quat
from rg_planner.core import PlannerConfig, plan
from rg_planner.learn.registry import load_scorer

OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "prism_w_handle")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="unified")
    ap.add_argument("--objects", default=",".join(OBJECTS))
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout-s", type=float, default=5.0)
    ap.add_argument("--restarts", type=int, default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    scorer = load_scorer(args.model)
    cfg = PlannerConfig(timeout_s=args.timeout_s)
    if args.restarts is not None:
        from dataclasses import replace

        cfg = replace(cfg, restarts=args.restarts)
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    report = {}
    for obj in [o for o in args.objects.split(",") if o]:
        rng = np.random.default_rng([args.seed, OBJECTS.index(obj) if obj in OBJECTS else 9])
        times, found, edges = [], 0, []
        for i in range(args.pairs):
            start = Pose.of(rng.uniform(-half, half), random_quat(rng))
            goal = Pose.of(rng.uniform(-half, half), random_quat(rng))
            t0 = time.perf_counter()
            res = plan(start, goal, scorer, obj, cfg, seed=i)
            times.append(time.perf_counter() - t0)
            if res.found:
                found += 1
                edges.append(len(res.waypoints) - 1)
        t = np.array(times)
        report[obj] = {"pairs": args.pairs, "found_rate": found / args.pairs,
                       "edges_median": float(np.median(edges)) if edges else None,
                       "edges_mean": float(np.mean(edges)) if edges else None,
                       "time_median_s": float(np.median(t)), "time_p95_s": float(np.percentile(t, 95))}
        r = report[obj]
        print(f"{obj:16s} found {100 * r['found_rate']:5.1f} %  edges median {r['edges_median']}  "
              f"time median {r['time_median_s']:.2f} s  p95 {r['time_p95_s']:.2f} s", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"model": args.model, "config": {"timeout_s": cfg.timeout_s, "restarts": cfg.restarts}, "objects": report}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
