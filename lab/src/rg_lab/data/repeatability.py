"""How repeatable is a reachability label? Simulate the same pose pairs several times.

    rg lab repeatability --object cube [--object mug ...] [--pairs 40] \\
        [--repeats 4] [--seed 777] [--processes 2] [--out results/label_repeatability.json]

Each pair (``sampling.sample_pairs``, generator seed ``--seed``) is run as datagen runs it (the sim
batch API, ``AimAndRollPolicy``, the controller's termination test as the label), ``--repeats``
times with different episode seeds: the reset's seeded perturbation (the rollers' initial
angles) is all that changes, i.e. the physics' sensitivity to a perturbation that the pose pair
does not see. Pairs whose grasp fails (in any repeat) are dropped.

Reported per object: usable pairs, mean reach rate, the fraction of pairs whose repeats all
agree, and an *oracle* precision at the planner's threshold: a classifier that knew each pair's
own reach rate (as measured over its repeats, from the pose pair alone nothing more can be
known) and said "reachable" when that rate is at least 0.75 would be right this often. It
bounds what any classifier of (start, goal) can reach on these pairs, up to the sampling error
of a few repeats.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rg_lab.data.datagen import DEFAULT_STEPS, sim_runner
from rg_lab.data.sampling import PairSamplingConfig, sample_pairs, shard_rng

DEFAULT_SEED = 777
THRESHOLD = 0.75
SEED_STRIDE = 1_000_000
"""Episode seed of pair i, repeat r: r * SEED_STRIDE + i."""


def summarize(reached: np.ndarray, threshold: float = THRESHOLD) -> dict[str, Any]:
    """``reached``: (pairs, repeats) 0/1 outcomes. Agreement, mean rate and oracle precision."""
    reached = np.asarray(reached, dtype=float)
    if reached.ndim != 2 or reached.shape[1] < 2:
        raise ValueError("need (pairs, repeats >= 2) outcomes")
    rate = reached.mean(axis=1)
    agree = np.all(reached == reached[:, :1], axis=1)
    sure = rate >= threshold
    return {
        "pairs": int(len(rate)),
        "repeats": int(reached.shape[1]),
        "reach_rate": float(rate.mean()) if len(rate) else float("nan"),
        "all_repeats_agree": float(agree.mean()) if len(rate) else float("nan"),
        "pairs_sometimes_reached": int(np.sum(rate > 0)),
        "pairs_always_reached": int(np.sum(rate == 1)),
        "oracle_predicted_reachable": int(sure.sum()),
        "oracle_precision": float(rate[sure].mean()) if sure.any() else float("nan"),
        "rate_histogram": {f"{k}/{reached.shape[1]}": int(np.sum(np.isclose(rate * reached.shape[1], k)))
                           for k in range(reached.shape[1] + 1)},
    }


def measure(object_name: str, pairs: int, repeats: int, seed: int, processes: int, steps: int = DEFAULT_STEPS,
            runner: Callable = sim_runner, advance: Callable[[int], None] = lambda n: None) -> dict[str, Any]:
    starts, goals = sample_pairs(shard_rng(seed, object_name, 0), pairs, PairSamplingConfig())
    idx = np.arange(pairs)
    first = runner(object_name, starts, goals, idx, steps, processes, advance)
    keep = np.array([o.ok for o in first], dtype=bool)
    outcomes = [[int(o.label) for o, k in zip(first, keep) if k]]
    for r in range(1, repeats):
        res = runner(object_name, starts[keep], goals[keep], r * SEED_STRIDE + idx[keep], steps, processes, advance)
        outcomes.append([int(o.label) if o.ok else -1 for o in res])
    reached = np.array(outcomes, dtype=int).T.reshape(int(keep.sum()), repeats)
    regrasp_failed = np.any(reached < 0, axis=1)  # a later repeat's grasp failed: no full set of outcomes
    out = summarize(reached[~regrasp_failed])
    out["grasp_failures"] = int((~keep).sum())
    out["dropped_regrasp_failures"] = int(regrasp_failed.sum())
    out["reasons_first_repeat"] = dict(sorted(Counter(o.reason for o, k in zip(first, keep) if k).items()))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from tqdm import tqdm

    p = argparse.ArgumentParser(prog="rg lab repeatability", description=__doc__.split("\n\n")[0])
    p.add_argument("--object", action="append", required=True, help="training object (repeatable)")
    p.add_argument("--pairs", type=int, default=40)
    p.add_argument("--repeats", type=int, default=4)
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="pair generator seed")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--out", default=None, help="JSON file (results of other objects in it are kept)")
    a = p.parse_args(argv)
    if a.pairs < 1 or a.repeats < 2 or a.processes < 1:
        p.error("--pairs >= 1, --repeats >= 2 and --processes >= 1 are required")
    doc: dict[str, Any] = {}
    if a.out and Path(a.out).is_file():
        doc = json.loads(Path(a.out).read_text())
    doc.setdefault("objects", {})
    from rg_lab.data.datagen import controller_version, sim_physics

    doc.update({"seed": a.seed, "steps": a.steps, "threshold": THRESHOLD, "controller_version": controller_version(),
                "physics": sim_physics(), "created_utc": datetime.now(UTC).isoformat(timespec="seconds")})
    for obj in a.object:
        bar = tqdm(desc=obj, unit="ep", file=sys.stderr)
        res = measure(obj, a.pairs, a.repeats, a.seed, a.processes, a.steps, advance=bar.update)
        bar.close()
        doc["objects"][obj] = res
        print(f"{obj}: {res['pairs']} pairs x {res['repeats']}: reach rate {res['reach_rate']:.2f}, all repeats agree "
              f"{res['all_repeats_agree']:.2f}, oracle precision@{THRESHOLD} {res['oracle_precision']:.2f} "
              f"({res['oracle_predicted_reachable']} pairs), histogram {res['rate_histogram']}")
        if a.out:
            Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            Path(a.out).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
