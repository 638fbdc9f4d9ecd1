"""Reachability classifier throughput: `uv run python benchmarks/bench_classifier.py`.

Scores batches of pose pairs for one object through ``LearnedScorer.score`` (the planner's
call), with a 1024-point object-frame cloud as input (resampled once to the model's point count
and cached, as in planning), and prints pairs scored per second (median over repeats of one
batch), the per-batch latency, and the first call's extra cost (resampling the cloud).

    --model NAME|PATH   a shipped model or a .pt file (default: the default architecture with
                        random weights; speed does not depend on the weights)
    --variants          also time 512 points and the authors' network (1024 points, mean pool)
    --batch 256 --cloud-points 1024 --seconds 3 --threads N (torch intra-op threads; default
                        torch's own choice, also timed with 1 thread)
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from rg_planner.learn.model import (
    LearnedScorer,
    ModelConfig,
    ReachabilityNet,
    parameter_count,
)
from rg_lab.data.sampling import sample_pairs


def _cloud(n: int, seed: int = 0) -> np.ndarray:
    """Points on the surface of the 68 mm cube (the size of the training objects)."""
    rng = np.random.default_rng(seed)
    h = 0.034
    p = rng.uniform(-h, h, size=(n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -h, h)
    return p


def time_scorer(scorer: LearnedScorer, batch: int, cloud_points: int, seconds: float) -> dict[str, float]:
    rng = np.random.default_rng(1)
    starts, goals = sample_pairs(rng, batch)
    cloud = _cloud(cloud_points)
    t0 = time.perf_counter()
    scorer.score(cloud, starts, goals)  # first call: resample + cache the cloud, warm up
    first_s = time.perf_counter() - t0
    times = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(times) < 5:
        t = time.perf_counter()
        scorer.score(cloud, starts, goals)
        times.append(time.perf_counter() - t)
    med = statistics.median(times)
    return {"pairs_per_s": batch / med, "batch_ms": 1e3 * med, "best_pairs_per_s": batch / min(times),
            "first_call_ms": 1e3 * first_s, "repeats": len(times)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--variants", action="store_true")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--cloud-points", type=int, default=1024)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args()

    torch.manual_seed(0)
    if a.model:
        from rg_planner.learn.registry import load_scorer

        cases = [(a.model, load_scorer(a.model))]
    else:
        configs = [("default (256 pts, mean+max, pose features)", ModelConfig())]
        if a.variants:
            configs += [("512 pts", ModelConfig(n_points=512)), ("authors' (1024 pts, mean)", ModelConfig.paper())]
        cases = [(name, LearnedScorer(ReachabilityNet(cfg))) for name, cfg in configs]

    default_threads = torch.get_num_threads()
    thread_counts = [a.threads] if a.threads else sorted({default_threads, 1}, reverse=True)
    print(f"torch {torch.__version__}, batch {a.batch}, {a.cloud_points}-point input cloud, "
          f"CPU threads available {default_threads}")
    for name, scorer in cases:
        for th in thread_counts:
            torch.set_num_threads(th)
            r = time_scorer(scorer, a.batch, a.cloud_points, a.seconds)
            print(f"{name}: {parameter_count(scorer.model)} params, {scorer.n_points} pts, {th} thread(s): "
                  f"{r['pairs_per_s']:.0f} pairs/s (median; best {r['best_pairs_per_s']:.0f}), "
                  f"{r['batch_ms']:.1f} ms/batch, first call {r['first_call_ms']:.1f} ms, {r['repeats']} repeats")
    torch.set_num_threads(default_threads)


if __name__ == "__main__":
    main()
