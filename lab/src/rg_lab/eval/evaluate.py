"""``rg eval``: the paper's ablation (section V-A, Fig. 6) reproduced in simulation.

Objects A-E (cube, cube_w_opening, mug, rectangular, prism_w_handle); conditions

* ``c1``: planner with the per-object model (A-D; E has none, it is never trained on),
* ``c2``: planner with the unified model (A-E),
* ``c3``: the controller alone, straight to the goal (A-E).

Per object ``--pairs`` random start/goal pairs in the workspace x ``--repeats`` repeats, under
the evaluation protocol (``rg_lab.eval.protocol``): starts and goals are drawn feasible (the
grasp-feasibility test and the sim's grasp at both); every trial draws its own physics (the
roller-object friction x 0.8-1.2, the object's mass x 0.8-1.2, the pivots' initial angles
(3 deg sd) and the rollers') and the controller sees a tracked pose 60 ms old with 0.3 mm /
0.3 deg noise per axis (``--nominal``: none of it). Every condition runs on the same trials.
Metrics: success at (5 mm, eq. 5 < 0.05) when the controller's own run ends, judged on the true
pose; the paper's Fig. 6 final position error (Euclidean) and final orientation error (eq. 5)
where the run ends by itself (a run the 600-step budget cut short goes on until no progress,
3000 steps at most; ``--no-final-approach``: at the end of the budget); control steps of the
run. The settings file states all of it (docs/evaluation_protocol.md).

Planning happens once per (object, pair, condition) from the requested start with the
planner's defaults (seeded by the pair); when no path is found the trial drives straight to
the goal (``plan_found`` is false in the results), which is what a user would do next.

Resumable: trials already in ``results.jsonl`` are skipped; a folder made with other settings,
or whose plans were made with other model weights (each plan records its model's SHA-256), is
refused rather than mixed. Outputs in ``--out``:
``results.jsonl`` (one line per trial), ``results.csv``, ``summary.md``, ``fig6.png`` and, with
``--record`` (default), Rerun recordings of the first pair of each object under each condition
(``trial_<object>_<condition>.rrd``) and, per object, of the first planner trial that succeeded
along a found path (``trial_<object>_<condition>_success.rrd``, Fig. 7).
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import asdict
from pathlib import Path

from rg_common.geometry import Pose

from .execution import map_trials, run_trial, trial_job
from .planning import check_resumable, plan_paths, plans_per_pair
from .report import figure, markdown, record_trial, summarise
from .protocol import NOMINAL, FinalApproach, Randomisation, protocol_flags
from .trials import CONDITION_NAMES, CONDITIONS, OBJECTS, Trial, conditions_for, draw_pairs


# ------------------------------------------------------------------ command
HELP = "the paper's ablation in simulation (conditions 1-3 on objects A-E)"


def register(sub) -> None:
    """Add ``eval`` to an ``argparse`` subparsers object (``rg eval``)."""
    e = sub.add_parser("eval", help=HELP, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(e)
    e.set_defaults(func=cmd_eval)


def main(argv: list[str] | None = None) -> int:
    """``rg lab eval``: the same command as ``rg eval``."""
    p = argparse.ArgumentParser(prog="rg lab eval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return cmd_eval(p.parse_args(argv))


def add_arguments(e: argparse.ArgumentParser) -> None:
    e.add_argument("--out", default="results/ablation", help="output folder (default: %(default)s)")
    e.add_argument("--objects", default=",".join(OBJECTS))
    e.add_argument("--conditions", default=",".join(CONDITIONS))
    e.add_argument("--pairs", type=int, default=5, help="start/goal pairs per object (default: %(default)s)")
    e.add_argument("--repeats", type=int, default=5, help="repeats per pair (default: %(default)s)")
    e.add_argument("--steps-per-waypoint", type=int, default=600)
    e.add_argument("--plan-timeout-s", type=float, default=30.0,
                   help="planning budget per pair (default: %(default)s s; pairs are planned in parallel over --processes)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--balanced-scores", action="store_true",
                   help="plan with the classifiers' class-balanced output (the authors' semantics) instead of the "
                        "prior-corrected probabilities")
    from rg_controller.core.execution import ExecutionConfig, WaypointFailure

    e.add_argument("--on-waypoint-failure", choices=[f.value for f in WaypointFailure],
                   default=ExecutionConfig.on_waypoint_failure.value,
                   help="when an intermediate waypoint cannot be reached (stuck, timed out): go on to the next one, "
                        "straight to the goal, or end the trial, as the controller service does (default: %(default)s)")
    e.add_argument("--nominal", action="store_true",
                   help="no randomisation: nominal friction and mass, pivots at 0, the true pose without delay")
    e.add_argument("--final-approach", action=argparse.BooleanOptionalAction, default=True,
                   help="final errors where the run ends by itself: a run the budget cut short goes on until no progress (default: on)")
    e.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="ControllerConfig override, repeatable (e.g. --set reach_margin=0.1)")
    e.add_argument("--planner-set", action="append", default=[], metavar="NAME=VALUE",
                   help="PlannerConfig override for the planner conditions' plans and re-plans, repeatable "
                        "(e.g. --planner-set max_extend_rot_rad=1.0472; 'none' for None)")
    e.add_argument("--plan-per-repeat", action="store_true",
                   help="planner conditions: plan each repeat afresh (planner seed pair + 1000 x repeat; repeat 0 keeps the "
                        "pair's seed) instead of once per pair, so that a cell averages over pairs x repeats plans, not "
                        "over pairs: one plan per pair makes a cell move by a whole pair's repeats when one plan changes")
    e.add_argument("--max-replans", type=int, default=2,
                   help="planner conditions: re-plan from the current pose when a waypoint is not reached, at most this "
                        "many times per trial, as the controller service does (default: %(default)s; 0: open loop)")
    e.add_argument("--replan-outside-mm", type=float, default=ExecutionConfig.replan_outside_m * 1000,
                   help="re-plan also when the object has left the workspace box by up to this much: from the nearest "
                        "pose inside the box, driven to first, as the controller service does (default: %(default)s mm; "
                        "0: only from inside the box, the behaviour before it existed)")
    e.add_argument("--processes", type=int, default=2)
    e.add_argument("--record", action=argparse.BooleanOptionalAction, default=True, help="Rerun recordings of pair 0 (default: on)")
    e.add_argument("--quick", action="store_true", help="CI size: cube and prism_w_handle, 1 pair, 1 repeat, 150 steps")
    e.add_argument("--steps", action="store_true",
                   help="run the primitive-step benchmark instead (rg_lab.eval.primitive_steps; `rg eval --steps --help`)")


def recorded_command(settings: dict) -> str:
    """The ``rg eval`` command line that makes ``settings`` (written to ``settings.json``):
    every option that differs from off, the overrides as ``--set`` / ``--planner-set``; what is
    recorded but not an option (the physics, the protocol) maps to ``--nominal`` /
    ``--no-final-approach`` or to nothing."""
    flags = [f"--{k.replace('_', '-')}" + ("" if isinstance(v, bool) else f" {v}") for k, v in settings.items()
             if k not in ("quick", "randomisation", "final_approach", "controller_overrides", "planner_overrides", "physics")
             and v is not False]
    flags += [f"--planner-set {k}={v}" for k, v in settings.get("planner_overrides", {}).items()]
    return " ".join(["rg eval", *flags, *protocol_flags(settings)])


def cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    if args.quick:
        args.objects, args.pairs, args.repeats, args.steps_per_waypoint = "cube,prism_w_handle", 1, 1, 150
        args.plan_timeout_s = min(args.plan_timeout_s, 3.0)
    objects = [o for o in args.objects.split(",") if o]
    conds = [c for c in args.conditions.split(",") if c]
    unknown = [o for o in objects if o not in OBJECTS] + [c for c in conds if c not in CONDITIONS]
    if unknown:
        print(f"rg eval: unknown object/condition {unknown}")
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = {k: getattr(args, k) for k in ("objects", "conditions", "pairs", "repeats", "steps_per_waypoint",
                                              "plan_timeout_s", "seed", "quick", "balanced_scores",
                                              "on_waypoint_failure", "max_replans", "replan_outside_mm")}
    if getattr(args, "plan_per_repeat", False):
        settings["plan_per_repeat"] = True
    args.randomisation = NOMINAL if getattr(args, "nominal", False) else Randomisation()
    args.final_approach = FinalApproach(enabled=getattr(args, "final_approach", True))
    from rg_lab.data.datagen import sim_physics

    settings["physics"] = sim_physics()  # the grasp force included
    settings["randomisation"] = args.randomisation.to_dict()
    settings["final_approach"] = asdict(args.final_approach)
    from .primitive_steps import parse_overrides

    args.controller_overrides = parse_overrides(getattr(args, "set", None) or [])
    if args.controller_overrides:
        settings["controller_overrides"] = args.controller_overrides
    from .planning import parse_planner_overrides

    args.planner_overrides = parse_planner_overrides(getattr(args, "planner_set", None) or [])
    if args.planner_overrides:
        settings["planner_overrides"] = args.planner_overrides
    plans_path = out / "plans.json"
    plans = json.loads(plans_path.read_text()) if plans_path.exists() else {}
    why = check_resumable(out, settings, plans)
    if why:
        print(f"rg eval: cannot resume: {why}; pass another --out (or remove the folder)")
        return 2
    pairs_by_obj: dict[str, list[tuple[Pose, Pose]]] = {}
    for obj in objects:
        key = f"pairs/{obj}"
        if key not in plans:
            drawn, stats = draw_pairs(obj, args.pairs, args.seed)
            plans[key] = [[s.to_dict(), g.to_dict()] for s, g in drawn]
            plans_path.write_text(json.dumps(plans))
            print(f"{obj}: {args.pairs} feasible pairs from {stats['drawn']} poses drawn "
                  f"({stats['infeasible']} infeasible, {stats['sim_grasp_failed']} not grasped by the sim)", flush=True)
        pairs_by_obj[obj] = [(Pose.of(s["pos_m"], s["quat_wxyz"]), Pose.of(g["pos_m"], g["quat_wxyz"])) for s, g in plans[key]]
        for c in conditions_for(obj, conds):
            if c == "c3" or f"{c}/{obj}" in plans:
                continue
            print(f"planning {obj} ({CONDITION_NAMES[c]}) ...", flush=True)
            plans[f"{c}/{obj}"] = plan_paths(obj, pairs_by_obj[obj], c, args.plan_timeout_s, processes=args.processes,
                                             balanced_scores=args.balanced_scores,
                                             planner_overrides=args.planner_overrides,
                                             per_pair=plans_per_pair(args))
            plans_path.write_text(json.dumps(plans))
    results_path = out / "results.jsonl"
    done = set()
    if results_path.exists():
        done = {json.loads(line)["key"] for line in results_path.read_text().splitlines() if line.strip()}
    jobs = []
    for obj in objects:
        for i in range(len(pairs_by_obj[obj])):
            for r in range(args.repeats):
                for c in conditions_for(obj, conds):
                    t = Trial(obj, i, r, c)
                    if t.key not in done:
                        jobs.append(trial_job(t, pairs_by_obj, plans, args, keep_trajectory=args.record and i == 0 and r == 0))
    print(f"{len(done)} trials done, {len(jobs)} to run", flush=True)
    with results_path.open("a") as f, tqdm(total=len(jobs), unit="trial") as bar:
        for row in map_trials(jobs, args.processes):
            traj = row.pop("trajectory", None)
            f.write(json.dumps(row) + "\n")
            f.flush()
            if traj is not None:
                row["trajectory"] = traj
                wps = next(j["waypoints"] for j in jobs if j["key"] == row["key"])
                record_trial(row, wps, out / f"trial_{row['object']}_{row['condition']}.rrd")
            bar.update(1)
    rows = [json.loads(line) for line in results_path.read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r["object"] in objects and r["condition"] in conds]
    if args.record:
        for path in record_planner_successes(rows, pairs_by_obj, plans, args, out):
            print(f"recorded {path}", flush=True)
    summary = summarise(rows)
    with (out / "results.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(summary[0]) if summary else ["object"])
        w.writeheader()
        w.writerows(summary)
    md = markdown(summary, settings, rows)
    (out / "summary.md").write_text(md)
    command = recorded_command(settings)
    (out / "settings.json").write_text(json.dumps({**settings, "command": command}, indent=1))
    figure(summary, out / "fig6.png")
    print(md)
    return 0




def record_planner_successes(rows: list[dict], pairs_by_obj: dict, plans: dict, args: argparse.Namespace, out: Path) -> list[Path]:
    """Fig. 7: per object, the first successful trial of a planner condition along a found path
    is simulated again (deterministic: same seeds and friction) with its trajectory kept and
    recorded as ``trial_<object>_<condition>_success.rrd`` (skipped when it exists)."""
    written = []
    ordered = sorted(rows, key=lambda r: (r["condition"], r["pair"], r["repeat"]))
    for obj in pairs_by_obj:
        hit = next((r for r in ordered
                    if r["object"] == obj and r["condition"] != "c3" and r["plan_found"] and r["success"]), None)
        if hit is None:
            continue
        path = out / f"trial_{obj}_{hit['condition']}_success.rrd"
        if path.exists():
            continue
        job = trial_job(Trial(obj, hit["pair"], hit["repeat"], hit["condition"]), pairs_by_obj, plans, args, keep_trajectory=True)
        row = run_trial(job)
        record_trial(row, job["waypoints"], path)
        written.append(path)
    return written
