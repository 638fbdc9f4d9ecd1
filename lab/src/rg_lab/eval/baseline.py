"""Straight-line baseline (the paper's condition 3): the controller alone, no planner, on
random start/goal pairs in the workspace, in the sim's batch API (no Zenoh).

    uv run rg lab baseline --pairs 20 --out results/controller_baseline

Start and goal positions are uniform in the workspace box, orientations uniform in SO(3)
(so relative rotations span 0-180 degrees), both feasible; the evaluation protocol of
``rg eval`` (``rg_lab.eval.protocol``: randomised physics, tracked pose with noise and latency,
final errors after the final approach). Writes ``baseline.jsonl`` (one line per episode,
resumable), ``baseline.json`` (summary), ``baseline.md`` and ``settings.json`` into ``--out``.
Every row also counts how often each roller read out of contact during the controller's run
(``contact_lost_share``, and ``contact_lost_share_early`` over its first 100 control steps);
``baseline.md`` gives the early share by outcome (successes, failures, drops).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, quat_angle_between, random_quat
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
            "final_pos_error_mm_median": float(np.median([1000 * r["final_pos_error_m"] for r in rs])) if rs else float("nan"),
            "final_orientation_error_median": float(np.median([r["final_orientation_error"] for r in rs])) if rs else float("nan"),
            "steps_median_success": float(np.median([r["steps"] for r in ok])) if ok else float("nan"),
            "terminations": {t: sum(1 for r in rs if r["termination"] == t) for t in sorted({r["termination"] for r in rs})},
        }
    return out


def markdown(summary: dict[str, dict], settings: dict, rows: list[dict]) -> str:
    lines = ["# Controller alone (condition 3): feasible random start/goal pairs", "",
             f"Settings: `{json.dumps(settings)}`", "",
             "Success at (5 mm, eq. 5 < 0.05) on the true pose when the controller's run ends; final errors after it "
             "ends by itself: a run the budget cut short goes on until no progress (protocol: `rg_lab.eval.protocol`, docs/evaluation_protocol.md).", "",
             "| object | episodes | success | median final e_p (mm) | median final e_q (eq. 5) | median steps (successes) | terminations |",
             "|---|---|---|---|---|---|---|"]
    for obj, s in summary.items():
        terms = ", ".join(f"{k} {v}" for k, v in s["terminations"].items())
        lines.append(f"| {obj} | {s['episodes']} | {100 * s['success_rate']:.0f} % | {s['final_pos_error_mm_median']:.1f} | "
                     f"{s['final_orientation_error_median']:.3f} | {s['steps_median_success']:.0f} | {terms} |")
    be = [r for r in rows if r["object"] != "cube" and r["grasp_ok"]]
    if be:
        lines += ["", f"All objects but the cube together: {100 * np.mean([r['success'] for r in be]):.0f} % of {len(be)} episodes "
                      f"({sum(r['success'] for r in be)} successes)."]
    lines += contact_lines(rows)
    return "\n".join(lines) + "\n"


def contact_lines(rows: list[dict]) -> list[str]:
    """Mean early contact-loss share (first 100 control steps, mean over the four rollers) by
    outcome: how often the rollers read out of contact while the run was still young."""
    from rg_controller.policy import CONTACT_FORCE_MIN_N

    rs = [r for r in rows if r["grasp_ok"] and "contact_lost_share_early" in r]
    if not rs:
        return []
    groups = {"successes": [r for r in rs if r["success"]], "failures": [r for r in rs if not r["success"]],
              "drops": [r for r in rs if r["termination"] == "dropped"]}
    cells = [f"{name} {np.mean([np.mean(r['contact_lost_share_early']) for r in g]):.2f} ({len(g)})"
             for name, g in groups.items() if g]
    return ["", f"Rollers out of contact in the first 100 control steps (sampled normal force < {CONTACT_FORCE_MIN_N} N; mean share over "
                "the four rollers; trials in brackets): " + ", ".join(cells) + "."]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rg lab baseline", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default=",".join(TRAINING_OBJECTS), help="comma-separated objects (default: the training objects)")
    p.add_argument("--pairs", type=int, default=20, help="feasible start/goal pairs per object (default: %(default)s)")
    p.add_argument("--steps", type=int, default=600, help="control-step budget of the controller's run (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--nominal", action="store_true", help="no randomisation (nominal physics, the true pose)")
    p.add_argument("--final-approach", action=argparse.BooleanOptionalAction, default=True,
                   help="final errors where the run ends by itself: a run the budget cut short goes on until no progress (default: on)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="ControllerConfig override, repeatable (e.g. --set reach_margin=0.1)")
    p.add_argument("--out", default="results/controller_baseline", help="output folder (default: %(default)s)")
    return p


def recorded_command(settings: dict) -> str:
    """The ``rg lab baseline`` command line that makes ``settings`` (written to ``settings.json``;
    ``--processes`` and ``--out`` do not change the episodes and are left out)."""
    from .protocol import protocol_flags

    return " ".join(["rg lab baseline", f"--objects {','.join(settings['objects'])}", f"--pairs {settings['pairs_per_object']}",
                     f"--steps {settings['steps']}", f"--seed {settings['seed']}", *protocol_flags(settings)])


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    from .execution import map_trials, trial_job
    from .protocol import NOMINAL, FinalApproach, Randomisation
    from .primitive_steps import parse_overrides
    from .trials import Trial, draw_pairs

    p = build_parser()
    args = p.parse_args(argv)
    objects = [o for o in args.objects.split(",") if o]
    args.steps_per_waypoint, args.on_waypoint_failure = args.steps, "next"
    args.randomisation = NOMINAL if args.nominal else Randomisation()
    args.final_approach = FinalApproach(enabled=args.final_approach)
    args.controller_overrides = parse_overrides(args.set)
    from rg_lab.data.datagen import sim_physics

    settings = {"objects": objects, "pairs_per_object": args.pairs, "steps": args.steps, "seed": args.seed,
                "randomisation": args.randomisation.to_dict(), "final_approach": asdict(args.final_approach),
                "controller_overrides": args.controller_overrides, "physics": sim_physics()}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings_path, rows_path = out / "settings.json", out / "baseline.jsonl"
    if settings_path.exists() and rows_path.exists():
        old = json.loads(settings_path.read_text())
        old.pop("command", None)  # folders from before it was recorded have none
        if old != settings:
            print(f"rg lab baseline: {out} holds episodes made with other settings; pass another --out")
            return 2
    settings_path.write_text(json.dumps({**settings, "command": recorded_command(settings)}, indent=1))
    done = {json.loads(line)["key"]: json.loads(line) for line in rows_path.read_text().splitlines() if line.strip()} \
        if rows_path.exists() else {}
    pairs_by_obj, jobs = {}, []
    for obj in objects:
        pairs_by_obj[obj], stats = draw_pairs(obj, args.pairs, args.seed)
        print(f"{obj}: {args.pairs} feasible pairs from {stats['drawn']} poses", flush=True)
        jobs += [j for j in (trial_job(Trial(obj, i, 0, "c3"), pairs_by_obj, {}, args) for i in range(args.pairs))
                 if j["key"] not in done]
    print(f"{len(done)} episodes done, {len(jobs)} to run", flush=True)
    t0 = time.time()
    with rows_path.open("a") as f, tqdm(total=len(jobs), unit="episode") as bar:
        for row in map_trials(jobs, args.processes):
            start, goal = pairs_by_obj[row["object"]][row["pair"]]
            row["relative_rotation_deg"] = math.degrees(quat_angle_between(goal.quat, start.quat))
            f.write(json.dumps(row) + "\n")
            f.flush()
            done[row["key"]] = row
            bar.update(1)
    rows = [r for r in done.values() if r["object"] in objects]
    summary = summarise(rows)
    (out / "baseline.json").write_text(json.dumps({"settings": settings, "summary": summary,
                                                   "wall_s": round(time.time() - t0, 1)}, indent=1))
    md = markdown(summary, settings, rows)
    (out / "baseline.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
