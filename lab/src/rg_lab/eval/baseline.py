"""Straight-line baseline (the paper's condition 3): the controller alone, no planner, on
random start/goal pairs in the workspace, in the sim's batch API (no Zenoh).

    uv run rg lab baseline --pairs 20 --out results/controller_baseline

Start and goal positions are uniform in the workspace box, orientations uniform in SO(3)
(so relative rotations span 0-180 degrees). Writes ``baseline.json`` (every episode) and
``baseline.md`` (per-object summary) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, pose_errors, quat_angle_between, random_quat
from rg_common.objects import TRAINING_OBJECTS

from rg_controller.core import ControllerConfig
from rg_controller.policy import AimAndRollPolicy


def random_pose(rng: np.random.Generator) -> Pose:
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(rng.uniform(-half, half), random_quat(rng))


@dataclass(frozen=True)
class GoalTable:
    """Policy factory for the batch API: the goal of each episode, looked up by its seed."""

    goals: dict
    config: ControllerConfig = ControllerConfig()

    def __call__(self, spec) -> AimAndRollPolicy:
        return AimAndRollPolicy(self.goals[spec.seed], self.config, object_name=spec.object_name)


def make_pairs_for(objects: list[str], seed: int, first_id: int = 0) -> list[tuple[str, int, Pose, Pose]]:
    """(object, episode id, start, goal) for each entry of ``objects``; ids count from first_id."""
    rng = np.random.default_rng(seed)
    return [(obj, first_id + i, random_pose(rng), random_pose(rng)) for i, obj in enumerate(objects)]


def summarise(rows: list[dict]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for obj in dict.fromkeys(r["object"] for r in rows):
        rs = [r for r in rows if r["object"] == obj and r["grasp_ok"]]
        ok = [r for r in rs if r["success"]]
        out[obj] = {
            "episodes": len(rs),
            "grasp_failures": sum(1 for r in rows if r["object"] == obj and not r["grasp_ok"]),
            "success_rate": len(ok) / len(rs) if rs else float("nan"),
            "pos_error_mm_median": float(np.median([1000 * r["pos_error_m"] for r in rs])) if rs else float("nan"),
            "orientation_error_median": float(np.median([r["orientation_error"] for r in rs])) if rs else float("nan"),
            "steps_median_success": float(np.median([r["steps"] for r in ok])) if ok else float("nan"),
            "terminations": {t: sum(1 for r in rs if r["termination"] == t) for t in sorted({r["termination"] for r in rs})},
        }
    return out


def markdown(summary: dict[str, dict], settings: dict) -> str:
    lines = ["# Controller alone (condition 3): random start/goal pairs in the workspace", "",
             f"Settings: `{json.dumps(settings)}`", "",
             "| object | episodes | success | median e_p (mm) | median e_q (eq. 5) | median steps (successes) | terminations |",
             "|---|---|---|---|---|---|---|"]
    for obj, s in summary.items():
        terms = ", ".join(f"{k} {v}" for k, v in s["terminations"].items())
        lines.append(f"| {obj} | {s['episodes']} | {100 * s['success_rate']:.0f} % | {s['pos_error_mm_median']:.1f} | "
                     f"{s['orientation_error_median']:.3f} | {s['steps_median_success']:.0f} | {terms} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from rg_lab.batch import EpisodeSpec, run_episodes  # the sim is only needed for this command

    p = argparse.ArgumentParser(prog="rg lab baseline", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default=",".join(TRAINING_OBJECTS), help="comma-separated objects (default: the training objects)")
    p.add_argument("--pairs", type=int, default=20, help="random start/goal pairs per object (default: %(default)s)")
    p.add_argument("--steps", type=int, default=600, help="control-step budget per episode (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--max-rounds", type=int, default=5, help="rounds of replacing ungraspable starts (default: %(default)s)")
    p.add_argument("--out", default="results/controller_baseline", help="output folder (default: %(default)s)")
    args = p.parse_args(argv)
    objects = [o for o in args.objects.split(",") if o]
    cfg = ControllerConfig(max_steps=args.steps)
    t0 = time.time()
    rows: list[dict] = []
    # a random start can be ungraspable (e.g. the mug's handle against an open finger): those
    # are counted as grasp failures and replaced by new pairs, up to --max-rounds times
    need = {o: args.pairs for o in objects}
    trajs: list = []
    for rnd in range(args.max_rounds):
        todo = [o for o in objects for _ in range(need[o])]
        if not todo:
            break
        pairs = make_pairs_for(todo, args.seed + 7919 * rnd, len(rows))
        factory = GoalTable({s: g for _, s, _, g in pairs}, cfg)
        specs = [EpisodeSpec(obj, start, seed=s, steps=args.steps + 1) for obj, s, start, _ in pairs]

        def progress(i, n, rnd=rnd):
            print(f"\rround {rnd}: {i}/{n} episodes, {time.time() - t0:.0f} s", end="", flush=True)

        trajs = run_episodes(specs, factory, processes=args.processes, progress=progress)
        print()
        for (obj, s, start, goal), tr in zip(pairs, trajs):
            final = Pose.of(tr.object_pos_m[-1], tr.object_quat_wxyz[-1])
            e_p, e_q = pose_errors(goal, final)
            status = _classify(cfg, tr, goal) if tr.grasp_ok else "grasp_failed"
            rows.append({"object": obj, "seed": s, "grasp_ok": tr.grasp_ok, "grasp_reason": tr.grasp_reason,
                         "start": start.to_dict(), "goal": goal.to_dict(), "settled": tr.settled.to_dict(),
                         "final": final.to_dict(), "pos_error_m": e_p, "orientation_error": e_q, "steps": tr.steps,
                         "termination": status, "success": status == "reached",
                         "relative_rotation_deg": math.degrees(quat_angle_between(goal.quat, tr.settled.quat))})
            if tr.grasp_ok:
                need[obj] -= 1
    settings = {"pairs_per_object": args.pairs, "steps": args.steps, "seed": args.seed, "timestep_s": trajs[0].timestep_s if trajs else None,
                "max_rounds": args.max_rounds}
    summary = summarise(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "baseline.json").write_text(json.dumps({"settings": settings, "summary": summary, "episodes": rows}, indent=1))
    md = markdown(summary, settings)
    (out / "baseline.md").write_text(md)
    print(md)
    return 0


def _classify(config: ControllerConfig, traj, goal: Pose) -> str:
    from rg_controller.core import classify_sequence

    poses = [Pose.of(p, q) for p, q in zip(traj.object_pos_m, traj.object_quat_wxyz)]
    status, _ = classify_sequence(config, poses, goal)
    return "timeout" if status.value == "running" else status.value


if __name__ == "__main__":
    raise SystemExit(main())
