"""``rg eval --steps``: the primitive-step benchmark of the low-level controller (issue 13, item 4).

From ``--starts`` feasible starts per object (poses uniform in the workspace box, orientations
uniform in SO(3), kept when the shared grasp-feasibility test passes them and the sim's grasp
holds the object there; ``--screen sim``: the sim's grasp alone), two primitive steps each:

* ``rot``: turn the settled object by ``--rot-deg`` (11 deg, the planner's step) about a random
  axis (uniform on the sphere) through its origin, position unchanged;
* ``trans``: shift it by ``--trans-mm`` (6 mm) in a random direction, orientation unchanged.

A goal must itself be feasible by the same screen (redrawn otherwise, up to 20 tries). Every
episode starts from the sim's grasp at the start (seeded reset) and runs the controller alone
(``AimAndRollPolicy``) with its own termination test; success = the controller's REACHED
(e_p < 5 mm and eq. 5 < 0.05).

Unwanted motion, measured at the end of the episode from the settled start (d = p_end - p_start,
r = rotation vector of R_end R_start^-1, both in the grasp frame):

* ``rot`` with commanded axis a and angle th: unwanted translation |d| (mm); unwanted rotation
  |r - (r.a) a| (the part off the commanded axis) combined with any overshoot max(0, r.a - th)
  (deg);
* ``trans`` with commanded direction u and length s: unwanted translation |d - (d.u) u| combined
  with the overshoot max(0, d.u - s) (mm); unwanted rotation |r| (deg).

Seeds: ``--seed`` picks the starts and step directions. The tuning set is seed 1, the reporting
set seed 2 (different starts); tune only on seed 1.

Resumable: one JSON line per episode in ``--out``/results.jsonl (keyed by object/kind/index); a
folder made with other settings is refused. ``summary.md`` and ``summary.json`` are rewritten
at the end. Controller options: ``--set name=value`` (a ``ControllerConfig`` field, repeatable).

    uv run rg eval --steps --seed 2 --out results/primitive_steps/final_report
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, quat_conj, quat_from_axis_angle, quat_mul, quat_to_rotvec, random_quat

OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "rectangular2", "prism_w_handle")
KINDS = ("rot", "trans")
TUNING_SEED = 1
REPORTING_SEED = 2


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_start(rng: np.random.Generator) -> Pose:
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(rng.uniform(-half, half), random_quat(rng))


def step_goal(kind: str, start: Pose, direction: np.ndarray, rot_rad: float, trans_m: float) -> Pose:
    if kind == "rot":
        return Pose.of(start.position, quat_mul(quat_from_axis_angle(direction, rot_rad), start.quat))
    return Pose.of(start.position + trans_m * direction, start.quat)


def unwanted_motion(kind: str, start: Pose, end: Pose, direction: np.ndarray, rot_rad: float, trans_m: float) -> tuple[float, float]:
    """(unwanted translation in mm, unwanted rotation in deg) of the episode, see module doc."""
    d = end.position - start.position
    r = quat_to_rotvec(quat_mul(end.quat, quat_conj(start.quat)))
    u = np.asarray(direction, dtype=float)
    if kind == "rot":
        along = float(r @ u)
        off = np.linalg.norm(r - along * u)
        return 1e3 * float(np.linalg.norm(d)), math.degrees(math.hypot(off, max(0.0, along - rot_rad)))
    along = float(d @ u)
    off = np.linalg.norm(d - along * u)
    return 1e3 * math.hypot(off, max(0.0, along - trans_m)), math.degrees(float(np.linalg.norm(r)))


SCREENS = ("shared", "sim")
"""How a start or goal is judged feasible: ``shared``, the one grasp-feasibility test
(``rg_common.feasibility.grasp_feasibility``, which the planner, datagen and ``rg eval`` use)
and then the sim's grasp; ``sim``, the sim's grasp alone (the committed cases of the rounds
before 2026-12-24's fifth session were drawn so)."""


def draw_cases(obj: str, starts: int, seed: int, rot_rad: float, trans_m: float, goal_draws: int = 20,
               max_draws: int = 400, screen: str = "shared") -> list[dict]:
    """``starts`` feasible starts of ``obj``, each with a feasible rot and trans goal (plain data);
    feasible as ``screen`` says (:data:`SCREENS`)."""
    from rg_common.contact_geometry import object_shape
    from rg_common.feasibility import grasp_feasibility
    from rg_sim.sim import HandSim

    if screen not in SCREENS:
        raise ValueError(f"screen must be one of {SCREENS}, got {screen!r}")
    shape = object_shape(obj) if screen == "shared" else None

    def holds(pose: Pose) -> bool:
        return shape is None or grasp_feasibility(shape, pose).ok

    sim = HandSim(obj)
    rng = np.random.default_rng([seed, OBJECTS.index(obj) if obj in OBJECTS else 99])
    cases: list[dict] = []
    for _ in range(max_draws):
        if len(cases) == starts:
            break
        requested = random_start(rng)
        sim_seed = int(rng.integers(1 << 30))
        if not holds(requested):
            continue
        res = sim.reset(obj, requested, sim_seed)
        if not res.ok:
            continue
        start = res.pose
        case = {"object": obj, "index": len(cases), "sim_seed": sim_seed, "requested": requested.to_dict(),
                "start": start.to_dict(), "goals": {}}
        for kind in KINDS:
            for _ in range(goal_draws):
                u = _unit(rng)
                goal = step_goal(kind, start, u, rot_rad, trans_m)
                if holds(goal) and sim.reset(obj, goal, sim_seed).ok:
                    case["goals"][kind] = {"direction": u.tolist(), "goal": goal.to_dict()}
                    break
        if len(case["goals"]) == len(KINDS):
            cases.append(case)
    if len(cases) < starts:
        raise RuntimeError(f"{obj}: only {len(cases)} feasible starts with feasible goals in {max_draws} draws")
    return cases


def config_digest(cfg) -> str:
    """Short digest of every field of a ControllerConfig (its defaults name the controller version)."""
    import hashlib
    from dataclasses import asdict

    return hashlib.sha256(json.dumps(asdict(cfg), sort_keys=True, default=str).encode()).hexdigest()[:12]


def parse_overrides(items: list[str]) -> dict:
    """``name=value`` pairs into typed ``ControllerConfig`` overrides (``--set``)."""
    from rg_controller.core import ControllerConfig

    from .overrides import parse_config_overrides

    return parse_config_overrides(ControllerConfig, items, "--set")


# ------------------------------------------------------------------ episodes
_SIM: dict = {}


def run_case(case: dict, kind: str, overrides: dict, rot_rad: float, trans_m: float) -> dict:
    from rg_controller.core import ControllerConfig
    from rg_controller.policy import AimAndRollPolicy
    from rg_lab.batch import EpisodeSpec, run_episode
    from rg_sim.sim import HandSim

    obj = case["object"]
    sim = _SIM.get("sim")
    if sim is None:
        sim = _SIM["sim"] = HandSim(obj)
    cfg = ControllerConfig(**overrides)
    g = case["goals"][kind]
    goal = Pose.of(g["goal"]["pos_m"], g["goal"]["quat_wxyz"])
    requested = Pose.of(case["requested"]["pos_m"], case["requested"]["quat_wxyz"])
    policy = AimAndRollPolicy(goal, cfg, object_name=obj)
    traj = run_episode(sim, EpisodeSpec(obj, requested, seed=case["sim_seed"], steps=cfg.max_steps + 1), policy)
    start = traj.settled
    end = Pose.of(traj.object_pos_m[-1], traj.object_quat_wxyz[-1])
    um, ud = unwanted_motion(kind, start, end, np.asarray(g["direction"]), rot_rad, trans_m)
    e_p = float(np.linalg.norm(goal.position - end.position))
    from rg_common.geometry import orientation_error

    q = traj.joint_positions
    base_idx = [hand.JOINT_INDEX[f"{f.name}_base"] for f in hand.REVOLUTE_FINGERS]
    palm = hand.JOINT_INDEX["D_base"]
    near = math.radians(0.5)
    at_stop = (np.any((q[:, base_idx] <= hand.JOINT_LOWER[base_idx] + near) | (q[:, base_idx] >= hand.JOINT_UPPER[base_idx] - near), axis=1)
               | (q[:, palm] <= hand.JOINT_LOWER[palm] + 5e-4))
    return {"key": f"{obj}/{kind}/{case['index']}", "object": obj, "kind": kind, "index": case["index"],
            "grasp_ok": bool(traj.grasp_ok), "termination": policy.termination.value,
            "success": policy.termination.value == "reached", "steps": int(policy.steps),
            "unwanted_mm": um, "unwanted_deg": ud, "pos_error_m": e_p,
            "orientation_error": float(orientation_error(goal.quat, end.quat)),
            "at_stop_fraction": float(np.mean(at_stop)), "healthy": bool(traj.healthy)}


# ------------------------------------------------------------------ reporting
def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for obj in OBJECTS:
        for kind in KINDS:
            rs = [r for r in rows if r["object"] == obj and r["kind"] == kind and r["grasp_ok"]]
            if not rs:
                continue
            ok = [r for r in rs if r["success"]]
            terms: dict[str, int] = {}
            for r in rs:
                terms[r["termination"]] = terms.get(r["termination"], 0) + 1
            out.append({"object": obj, "kind": kind, "episodes": len(rs), "success": len(ok),
                        "success_rate": len(ok) / len(rs),
                        "unwanted_mm_median": float(np.median([r["unwanted_mm"] for r in rs])),
                        "unwanted_deg_median": float(np.median([r["unwanted_deg"] for r in rs])),
                        "steps_median": float(np.median([r["steps"] for r in rs])),
                        "steps_median_success": float(np.median([r["steps"] for r in ok])) if ok else float("nan"),
                        "terminations": terms})
    return out


def markdown(summary: list[dict], settings: dict) -> str:
    lines = ["# Primitive steps of the controller alone", "", f"Settings: `{json.dumps(settings)}`", "",
             "Unwanted motion: translation / rotation beyond or off the commanded one (see "
             "`rg_lab.eval.primitive_steps`), medians over all episodes.", "",
             "| object | step | episodes | success | unwanted mm (median) | unwanted deg (median) | steps (median, successes) | terminations |",
             "|---|---|---|---|---|---|---|---|"]
    for s in summary:
        terms = ", ".join(f"{k} {v}" for k, v in sorted(s["terminations"].items()))
        lines.append(f"| {s['object']} | {s['kind']} | {s['episodes']} | {s['success']}/{s['episodes']} "
                     f"({100 * s['success_rate']:.0f} %) | {s['unwanted_mm_median']:.2f} | {s['unwanted_deg_median']:.2f} | "
                     f"{s['steps_median_success']:.0f} | {terms} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ command
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rg eval --steps", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/primitive_steps/run", help="output folder (default: %(default)s)")
    p.add_argument("--objects", default=",".join(OBJECTS))
    p.add_argument("--kinds", default=",".join(KINDS))
    p.add_argument("--starts", type=int, default=25, help="feasible starts per object (default: %(default)s)")
    p.add_argument("--seed", type=int, default=REPORTING_SEED,
                   help=f"start/direction seed: {TUNING_SEED} = tuning set, {REPORTING_SEED} = reporting set (default: %(default)s)")
    p.add_argument("--rot-deg", type=float, default=11.0)
    p.add_argument("--trans-mm", type=float, default=6.0)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="ControllerConfig override (repeatable)")
    p.add_argument("--cases", default=None, help="cases file to reuse (default: OUT/cases.json, drawn when missing)")
    p.add_argument("--screen", choices=SCREENS, default="shared",
                   help="how drawn starts and goals are judged feasible: the shared grasp-feasibility test and then the "
                        "sim's grasp (default), or the sim's grasp alone (the committed cases before 2026-12-24's "
                        "fifth session; pass it to reuse or resume those)")
    return p


def _relative_to_cwd(path: str) -> str:
    """``path`` relative to the working directory when it lies under it (the checkout, for a
    committed results folder), else as given."""
    p = Path(path).absolute()
    try:
        return str(p.relative_to(Path.cwd().absolute()))
    except ValueError:
        return path


def recorded_command(argv: list[str]) -> str:
    """The command line written to ``settings.json``: ``argv`` with the ``--out`` and
    ``--cases`` paths relative to the working directory (so a folder run from the checkout
    records ``--out results/...``, not this machine's absolute path)."""
    words = list(argv)
    for i, w in enumerate(words):
        for flag in ("--out", "--cases"):
            if w == flag and i + 1 < len(words):
                words[i + 1] = _relative_to_cwd(words[i + 1])
            elif w.startswith(flag + "="):
                words[i] = flag + "=" + _relative_to_cwd(w[len(flag) + 1:])
    return " ".join(["rg eval --steps", *words])


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    from rg_controller.core import ControllerConfig

    args = build_parser().parse_args(argv)
    objects = [o for o in args.objects.split(",") if o]
    kinds = [k for k in args.kinds.split(",") if k]
    bad = [o for o in objects if o not in OBJECTS] + [k for k in kinds if k not in KINDS]
    if bad:
        print(f"rg eval --steps: unknown object/kind {bad}")
        return 2
    overrides = parse_overrides(args.set)
    rot_rad, trans_m = math.radians(args.rot_deg), 1e-3 * args.trans_mm
    from rg_lab.data.datagen import sim_physics

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = {"starts": args.starts, "seed": args.seed, "rot_deg": args.rot_deg, "trans_mm": args.trans_mm,
                "overrides": overrides, "controller": config_digest(ControllerConfig(**overrides)), "physics": sim_physics()}
    if args.screen != "sim":  # folders from before the option were screened by the sim's grasp alone
        settings["screen"] = args.screen
    spath = out / "settings.json"
    if spath.exists():
        old = json.loads(spath.read_text())
        for k, v in settings.items():
            if old.get(k) != v:
                print(f"rg eval --steps: cannot resume: {spath} has {k}={old.get(k)!r}, this run {v!r}; pass another --out")
                return 2
    cases_path = Path(args.cases) if args.cases else out / "cases.json"
    if args.cases and not cases_path.exists():
        print(f"rg eval --steps: --cases {cases_path} does not exist (without --cases the cases are drawn into OUT/cases.json)",
              file=sys.stderr)
        return 2
    cases: dict = json.loads(cases_path.read_text()) if cases_path.exists() else {}
    key = f"{args.seed}/{args.starts}/{args.rot_deg}/{args.trans_mm}" + ("" if args.screen == "sim" else f"/{args.screen}")
    for obj in objects:
        if f"{key}/{obj}" not in cases:
            print(f"drawing {args.starts} feasible starts for {obj} ...", flush=True)
            cases[f"{key}/{obj}"] = draw_cases(obj, args.starts, args.seed, rot_rad, trans_m, screen=args.screen)
            cases_path.write_text(json.dumps(cases))
    spath.write_text(json.dumps({**settings, "command": recorded_command(argv or [])}, indent=1))
    results = out / "results.jsonl"
    done = {json.loads(x)["key"] for x in results.read_text().splitlines() if x.strip()} if results.exists() else set()
    jobs = [(c, k) for obj in objects for c in cases[f"{key}/{obj}"] for k in kinds if f"{obj}/{k}/{c['index']}" not in done]
    print(f"{len(done)} episodes done, {len(jobs)} to run", flush=True)
    t0 = time.perf_counter()
    with results.open("a") as f, tqdm(total=len(jobs), unit="ep") as bar:
        for c, k in jobs:
            row = run_case(c, k, overrides, rot_rad, trans_m)
            f.write(json.dumps(row) + "\n")
            f.flush()
            bar.update(1)
    rows = [json.loads(x) for x in results.read_text().splitlines() if x.strip()]
    rows = [r for r in rows if r["object"] in objects and r["kind"] in kinds]
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    md = markdown(summary, settings)
    (out / "summary.md").write_text(md)
    print(md)
    print(f"{len(jobs)} episodes in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
