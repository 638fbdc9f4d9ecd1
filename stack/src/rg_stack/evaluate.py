"""``rg eval``: the paper's ablation (section V-A, Fig. 6) reproduced in simulation.

Objects A-E (cube, cube_w_opening, mug, rectangular, prism_w_handle); conditions

* ``c1``: planner with the per-object model (A-D; E has none, it is never trained on),
* ``c2``: planner with the unified model (A-E),
* ``c3``: the controller alone, straight to the goal (A-E).

Per object ``--pairs`` random start/goal pairs in the workspace x ``--repeats`` repeats. A
repeat changes the sim's seeded perturbations: the rollers' initial angles (the reset's seed)
and the friction of the object's surfaces (a factor drawn in ``FRICTION_RANGE``). Every
condition runs on the same trials. Metrics as the paper: final position error (Euclidean),
final orientation error (eq. 5), control steps; plus the success rate at (5 mm, 0.05).

Starts are screened: a drawn start that the hand cannot grasp (e.g. the mug's handle against a
fully open finger) is redrawn, so every trial starts from a real grasp.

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
import multiprocessing as mp
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, pose_errors, random_quat

OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "prism_w_handle")
LABELS = {"cube": "A", "cube_w_opening": "B", "mug": "C", "rectangular": "D", "prism_w_handle": "E"}
CONDITIONS = ("c1", "c2", "c3")
CONDITION_NAMES = {"c1": "planner + per-object model", "c2": "planner + unified model", "c3": "controller alone"}
UNIFIED = "unified"
FRICTION_RANGE = (0.8, 1.2)
"""Repeats scale the object's friction coefficients by a factor drawn uniformly in this range."""
REPEAT_SEED_STRIDE = 1000


@dataclass(frozen=True)
class Trial:
    object: str
    pair: int
    repeat: int
    condition: str

    @property
    def key(self) -> str:
        return f"{self.object}/{self.pair}/{self.repeat}/{self.condition}"


def conditions_for(obj: str, conditions: Iterable[str]) -> list[str]:
    """E has no per-object model: condition 1 does not apply to it."""
    return [c for c in conditions if not (c == "c1" and obj == "prism_w_handle")]


def random_pose(rng: np.random.Generator) -> Pose:
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(rng.uniform(-half, half), random_quat(rng))


def friction_scale(obj: str, pair: int, repeat: int, seed: int) -> float:
    rng = np.random.default_rng([seed, pair, repeat, OBJECTS.index(obj) if obj in OBJECTS else 99])
    return float(rng.uniform(*FRICTION_RANGE)) if repeat > 0 else 1.0


def draw_pairs(obj: str, pairs: int, seed: int, max_draws: int = 200) -> list[tuple[Pose, Pose]]:
    """Random (start, goal) pairs whose start the hand can grasp (screened in the sim)."""
    from rg_sim.sim import HandSim

    sim = HandSim(obj)
    rng = np.random.default_rng([seed, OBJECTS.index(obj) if obj in OBJECTS else 99])
    out: list[tuple[Pose, Pose]] = []
    for _ in range(max_draws):
        if len(out) == pairs:
            break
        start, goal = random_pose(rng), random_pose(rng)
        if sim.reset(obj, start, seed=0).ok:
            out.append((start, goal))
    if len(out) < pairs:
        raise RuntimeError(f"{obj}: only {len(out)} graspable starts in {max_draws} draws")
    return out


# ------------------------------------------------------------------ planning
def condition_model(obj: str, condition: str) -> str:
    """The shipped model a planner condition uses for ``obj``."""
    from rg_planner.learn.registry import model_for_object

    model = UNIFIED if condition == "c2" else model_for_object(obj)
    if model is None:
        raise RuntimeError(f"no per-object model for {obj}")
    return model


def model_sha256(model: str) -> str:
    from rg_planner.learn.card import file_sha256
    from rg_planner.learn.registry import model_path

    return file_sha256(model_path(model))


def check_resumable(out: Path, settings: dict, plans: dict) -> str | None:
    """Why the trials in ``out`` cannot be resumed with these settings and models (None: they can)."""
    path = out / "settings.json"
    if path.exists():
        old = json.loads(path.read_text())
        for k in ("pairs", "repeats", "steps_per_waypoint", "seed", "quick"):
            if k in old and old[k] != settings[k]:
                return f"{path} was made with {k}={old[k]!r}, this run has {settings[k]!r}"
        # folders from before the option existed stopped at the first unreached waypoint
        if old.get("on_waypoint_failure", "stop") != settings["on_waypoint_failure"]:
            return (f"{path} was made with on_waypoint_failure={old.get('on_waypoint_failure', 'stop')!r}, "
                    f"this run has {settings['on_waypoint_failure']!r}")
    for key, paths in plans.items():
        if key.startswith("pairs/") or not paths:
            continue
        cond, obj = key.split("/", 1)
        if paths[0].get("model_sha256") != model_sha256(condition_model(obj, cond)):
            return f"the {cond} plans for {obj} in {out / 'plans.json'} were made with another {paths[0].get('model')!r} model"
        if bool(paths[0].get("balanced_scores", False)) != settings["balanced_scores"]:
            return f"the {cond} plans for {obj} were made with balanced_scores={paths[0].get('balanced_scores', False)}"
        if paths[0].get("timeout_s") != settings["plan_timeout_s"]:
            return f"the {cond} plans for {obj} were made with a {paths[0].get('timeout_s')} s planning budget"
    return None


def plan_paths(obj: str, pairs: list[tuple[Pose, Pose]], condition: str, timeout_s: float,
               scorer=None, model: str | None = None, sha: str = "", processes: int = 1,
               balanced_scores: bool = False) -> list[dict]:
    """Waypoints (without the start) per pair for a planner condition, planned in ``processes``
    worker processes (one torch thread and one copy of the model each). ``scorer``: injected
    instead of the condition's shipped model (in this process; for tests)."""
    jobs = [(obj, i, start.to_dict(), goal.to_dict(), timeout_s) for i, (start, goal) in enumerate(pairs)]
    if scorer is None:
        model = condition_model(obj, condition)
        sha = model_sha256(model)
        if processes > 1 and len(jobs) > 1:
            with mp.get_context("spawn").Pool(min(processes, len(jobs)), initializer=_init_planner,
                                              initargs=(model, balanced_scores)) as pool:
                results = pool.map(_plan_one, jobs, chunksize=1)
        else:
            _init_planner(model, balanced_scores)
            results = [_plan_one(j) for j in jobs]
    else:
        _PLANNER["scorer"] = scorer
        results = [_plan_one(j) for j in jobs]
    return [{"model": model, "model_sha256": sha, "balanced_scores": balanced_scores, **r} for r in results]


_PLANNER: dict = {}


def _init_planner(model: str, balanced_scores: bool = False) -> None:
    import torch
    from rg_planner.learn.registry import load_scorer

    torch.set_num_threads(1)
    _PLANNER["scorer"] = load_scorer(model, use_prior=not balanced_scores)


def _plan_one(job: tuple) -> dict:
    from rg_planner.core import PlannerConfig, plan

    obj, i, start, goal, timeout_s = job
    start = Pose.of(start["pos_m"], start["quat_wxyz"])
    goal = Pose.of(goal["pos_m"], goal["quat_wxyz"])
    t0 = time.perf_counter()
    res = plan(start, goal, _PLANNER["scorer"], obj, PlannerConfig(timeout_s=timeout_s), seed=i)
    wall = time.perf_counter() - t0
    wps = [w.to_dict() for w in res.waypoints[1:]] if res.found else [goal.to_dict()]
    return {"found": bool(res.found), "waypoints": wps, "planning_time_s": wall, "timeout_s": timeout_s,
            "timed_out": bool(res.timed_out),
            "edge_scores": [float(x) for x in res.edge_scores]}


# ------------------------------------------------------------------ execution (worker processes)
_SIM: dict = {}


def apply_friction_scale(sim, scale: float):
    """Scale the roller-object friction of the pair; returns a function that undoes it.

    MuJoCo takes the larger friction of two geoms of equal priority, and the rollers' is 1.0, so
    scaling only the object's geoms changed nothing below 1 (issue 13: 34 of 46 repeats with a
    scale <= 1 equal to repeat 0 within 1 um). The object's geoms get a higher priority, so the
    pair uses the object's (scaled) friction; all geoms share solref, solimp and condim, so at
    scale 1 the physics is unchanged."""
    geoms = list(sim.object_geoms)
    friction = sim.model.geom_friction[geoms].copy()
    priority = sim.model.geom_priority[geoms].copy()
    sim.model.geom_friction[geoms] = friction * scale
    sim.model.geom_priority[geoms] = priority + 1

    def restore() -> None:
        sim.model.geom_friction[geoms] = friction
        sim.model.geom_priority[geoms] = priority

    return restore


def _run_trial(job: dict) -> dict:
    from rg_controller.core import ControllerConfig
    from rg_controller.core.execution import ExecutionConfig
    from rg_controller.policy import WaypointPolicy
    from rg_sim.batch import EpisodeSpec, run_episode
    from rg_sim.sim import HandSim

    sim = _SIM.get("sim")
    if sim is None:
        sim = _SIM["sim"] = HandSim(job["object"])
    sim.load(job["object"])
    restore = apply_friction_scale(sim, job["friction_scale"])
    try:
        start = Pose.of(job["start"]["pos_m"], job["start"]["quat_wxyz"])
        goal = Pose.of(job["goal"]["pos_m"], job["goal"]["quat_wxyz"])
        wps = tuple(Pose.of(w["pos_m"], w["quat_wxyz"]) for w in job["waypoints"])
        cfg = ControllerConfig(max_steps=job["steps_per_waypoint"])
        policy = WaypointPolicy(wps, cfg, execution=ExecutionConfig(job["on_waypoint_failure"]), object_name=job["object"])
        budget = job["steps_per_waypoint"] * len(wps) + 1
        traj = run_episode(sim, EpisodeSpec(job["object"], start, seed=job["sim_seed"], steps=budget), policy)
    finally:
        restore()
    final = Pose.of(traj.object_pos_m[-1], traj.object_quat_wxyz[-1])
    e_p, e_q = pose_errors(goal, final)
    row = {k: job[k] for k in ("key", "object", "pair", "repeat", "condition", "friction_scale", "sim_seed", "plan_found")}
    row.update({"grasp_ok": traj.grasp_ok, "pos_error_m": e_p, "orientation_error": e_q, "steps": policy.total_steps,
                "termination": policy.termination.value, "waypoints_reached": policy.reached_waypoints,
                "waypoints_passed": policy.passed_waypoints,
                "episodes": [[i, t.value, n] for i, t, n in policy.outcomes],
                "waypoints": len(wps), "success": bool(e_p < 0.005 and e_q < 0.05), "final": final.to_dict()})
    if job.get("keep_trajectory"):
        row["trajectory"] = {"pos_m": traj.object_pos_m[::2].tolist(), "quat_wxyz": traj.object_quat_wxyz[::2].tolist(),
                             "joints": traj.joint_positions[::2].tolist()}
    return row


# ------------------------------------------------------------------ reporting
def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for obj in OBJECTS:
        for c in CONDITIONS:
            rs = [r for r in rows if r["object"] == obj and r["condition"] == c and r["grasp_ok"]]
            if not rs:
                continue
            ep = np.array([1000 * r["pos_error_m"] for r in rs])
            eq = np.array([r["orientation_error"] for r in rs])
            st = np.array([r["steps"] for r in rs])
            out.append({"object": obj, "label": LABELS[obj], "condition": c, "trials": len(rs),
                        "success_rate": float(np.mean([r["success"] for r in rs])),
                        "pos_error_mm_mean": float(ep.mean()), "pos_error_mm_std": float(ep.std()),
                        "orientation_error_mean": float(eq.mean()), "orientation_error_std": float(eq.std()),
                        "steps_mean": float(st.mean()), "steps_std": float(st.std()),
                        "plan_found_rate": float(np.mean([r["plan_found"] for r in rs])) if c != "c3" else float("nan")})
    return out


def markdown(summary: list[dict], settings: dict, rows: list[dict]) -> str:
    lines = ["# Ablation in simulation (paper section V-A, Fig. 6)", "", f"Settings: `{json.dumps(settings)}`", "",
             "| object | condition | trials | success | e_p mm (mean ± sd) | e_q eq. 5 (mean ± sd) | steps (mean ± sd) | plan found |",
             "|---|---|---|---|---|---|---|---|"]
    for s in summary:
        pf = "–" if s["condition"] == "c3" else f"{100 * s['plan_found_rate']:.0f} %"
        lines.append(f"| {s['label']} {s['object']} | {s['condition']} | {s['trials']} | {100 * s['success_rate']:.0f} % | "
                     f"{s['pos_error_mm_mean']:.1f} ± {s['pos_error_mm_std']:.1f} | {s['orientation_error_mean']:.3f} ± "
                     f"{s['orientation_error_std']:.3f} | {s['steps_mean']:.0f} ± {s['steps_std']:.0f} | {pf} |")
    groups = (("Objects B-E together", ("cube",)), ("Objects B-D together (condition 1's objects)", ("cube", "prism_w_handle")))
    for title, left_out in groups:
        lines += ["", f"{title}:", ""]
        for c in CONDITIONS:
            rs = [r for r in rows if r["condition"] == c and r["object"] not in left_out and r["grasp_ok"]]
            if rs:
                lines.append(f"- {c} ({CONDITION_NAMES[c]}): success {100 * np.mean([r['success'] for r in rs]):.0f} % of "
                             f"{len(rs)} trials; final e_p {1000 * np.mean([r['pos_error_m'] for r in rs]):.1f} mm, "
                             f"e_q {np.mean([r['orientation_error'] for r in rs]):.3f} (means)")
    return "\n".join(lines) + "\n"


def figure(summary: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [("pos_error_mm", "final position error (mm)"), ("orientation_error", "final orientation error (eq. 5)"),
               ("steps", "control steps")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    width = 0.26
    for ax, (m, title) in zip(axes, metrics):
        for j, c in enumerate(CONDITIONS):
            xs, ys, es = [], [], []
            for i, obj in enumerate(OBJECTS):
                s = next((s for s in summary if s["object"] == obj and s["condition"] == c), None)
                if s is not None:
                    xs.append(i + (j - 1) * width)
                    ys.append(s[f"{m}_mean"])
                    es.append(s[f"{m}_std"])
            if xs:
                # ±1 sd, the lower bar cut at zero (errors and steps are never negative)
                lower = np.minimum(es, ys)
                ax.bar(xs, ys, width, yerr=[lower, es], capsize=3, label=f"condition {c[1]}: {CONDITION_NAMES[c]}")
        ax.set_xticks(range(len(OBJECTS)), [LABELS[o] for o in OBJECTS])
        ax.set_title(title)
    axes[0].axhline(5.0, color="k", lw=0.8, ls="--")
    axes[1].axhline(0.05, color="k", lw=0.8, ls="--")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def record_trial(row: dict, waypoints: list[dict], path: Path) -> None:
    """A Rerun recording of one trial: the object's trajectory, its waypoints and the goal (Fig. 7)."""
    import rerun as rr

    from rg_common.geometry import wxyz_to_xyzw
    from rg_common.objects import OBJECTS as SIZES

    rec = rr.RecordingStream(application_id="rg_eval", recording_id=row["key"])
    rec.save(str(path))
    size = SIZES[row["object"]].size_m
    traj = row["trajectory"]
    wp = np.array([w["pos_m"] for w in waypoints])
    rec.log("waypoints", rr.Points3D(wp, radii=0.0015, labels=[f"w{i + 1}" for i in range(len(wp))]), static=True)
    rec.log("waypoints/path", rr.LineStrips3D([np.vstack([traj["pos_m"][0], wp])]), static=True)
    for k, (p, q) in enumerate(zip(traj["pos_m"], traj["quat_wxyz"])):
        rec.set_time("step", sequence=2 * k)
        rec.log("object", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=wxyz_to_xyzw(q))))
        rec.log("object/box", rr.Boxes3D(half_sizes=[np.asarray(size) / 2]))
        rec.log("trajectory", rr.Points3D([p], radii=0.0005))
    rec.flush()


# ------------------------------------------------------------------ command
def register(sub) -> None:
    e = sub.add_parser("eval", help="the paper's ablation in simulation (conditions 1-3 on objects A-E)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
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
    e.add_argument("--processes", type=int, default=2)
    e.add_argument("--record", action=argparse.BooleanOptionalAction, default=True, help="Rerun recordings of pair 0 (default: on)")
    e.add_argument("--quick", action="store_true", help="CI size: cube and prism_w_handle, 1 pair, 1 repeat, 150 steps")
    e.add_argument("--steps", action="store_true",
                   help="run the primitive-step benchmark instead (rg_stack.primitive_steps; `rg eval --steps --help`)")
    e.set_defaults(func=cmd_eval)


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
                                              "on_waypoint_failure")}
    settings["friction_range"] = FRICTION_RANGE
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
            plans[key] = [[s.to_dict(), g.to_dict()] for s, g in draw_pairs(obj, args.pairs, args.seed)]
            plans_path.write_text(json.dumps(plans))
        pairs_by_obj[obj] = [(Pose.of(s["pos_m"], s["quat_wxyz"]), Pose.of(g["pos_m"], g["quat_wxyz"])) for s, g in plans[key]]
        for c in conditions_for(obj, conds):
            if c == "c3" or f"{c}/{obj}" in plans:
                continue
            print(f"planning {obj} ({CONDITION_NAMES[c]}) ...", flush=True)
            plans[f"{c}/{obj}"] = plan_paths(obj, pairs_by_obj[obj], c, args.plan_timeout_s, processes=args.processes,
                                             balanced_scores=args.balanced_scores)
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
        for row in _map(jobs, args.processes):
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
    flags = [f"--{k.replace('_', '-')}" + ("" if isinstance(v, bool) else f" {v}") for k, v in settings.items()
             if k not in ("quick", "friction_range") and v is not False]
    (out / "settings.json").write_text(json.dumps({**settings, "command": "rg eval " + " ".join(flags)}, indent=1))
    figure(summary, out / "fig6.png")
    print(md)
    return 0


def trial_job(t: Trial, pairs_by_obj: dict, plans: dict, args: argparse.Namespace, keep_trajectory: bool = False) -> dict:
    """Everything a worker needs to run trial ``t`` (plain data: it goes to another process)."""
    start, goal = pairs_by_obj[t.object][t.pair]
    p = plans[f"{t.condition}/{t.object}"][t.pair] if t.condition != "c3" else {"found": False, "waypoints": [goal.to_dict()]}
    return {"key": t.key, **asdict(t), "start": start.to_dict(), "goal": goal.to_dict(),
            "waypoints": p["waypoints"], "plan_found": bool(p["found"]),
            "friction_scale": friction_scale(t.object, t.pair, t.repeat, args.seed),
            "sim_seed": args.seed * REPEAT_SEED_STRIDE + t.repeat,
            "steps_per_waypoint": args.steps_per_waypoint, "on_waypoint_failure": args.on_waypoint_failure,
            "keep_trajectory": keep_trajectory}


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
        row = _run_trial(job)
        record_trial(row, job["waypoints"], path)
        written.append(path)
    return written


def _map(jobs: list[dict], processes: int):
    if processes <= 1:
        yield from map(_run_trial, jobs)
        return
    with mp.get_context("spawn").Pool(processes) as pool:
        yield from pool.imap_unordered(_run_trial, jobs, chunksize=1)
