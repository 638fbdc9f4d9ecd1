"""Our RRT planner against OMPL's RRTConnect and RRT on the same problem (issue 20, item 5).

    uv run python benchmarks/bench_ompl.py [--pairs 50] [--objects cube,mug] [--budget-s 2]
                                           [--json benchmarks/results/bench_ompl.json]

The same problem for every planner:

* **states**: SE(3) poses of the object, positions in the planner's workspace box
  ±(20, 20, 15) mm, orientations on SO(3); valid = the hand can grasp the object there
  (``rg_planner.core.feasible.GraspFeasibility`` = ``rg_common.feasibility.grasp_feasibility``'s
  ``ok``): OMPL's state validity checker, our planner's candidate filter.
* **motions**: reachable iff the shipped classifier (``--model``, default ``unified``, the
  service's fast scorer with its prior correction, 1 torch thread, denormals flushed) scores the
  edge above the threshold (0.75): OMPL's motion validator (one classifier call per motion, as
  OMPL asks), our planner's edge test.
* **metric**: OMPL's SE(3) distance weighted as our eq. 1 (position / 5 mm, SO(3) distance
  (half the rotation angle) / (0.05 sqrt 2), so that small motions cost as rho), range = our
  maximum extension (120 deg in that metric); goal = the exact goal pose (threshold 1e-6).
* **budget**: the same wall-time budget per query (``--budget-s``); ours is the planner's
  default configuration (10 restarts, robust ranking, K = 500) with ``timeout_s`` = the budget.
* **pairs**: per object ``--pairs`` start/goal pairs, both grasp-feasible: the start uniform in
  the box and on SO(3), the goal the start turned about a random axis by an angle uniform in
  [``--min-rot-deg``, ``--max-rot-deg``] = [45, 135] deg and moved by up to ``--max-shift-m``
  = 5 mm per axis (the reorientations of the paper's tasks; seeded, the same pairs for every planner).

Reported per object and planner: found rate, path edges (median), time (median over all
queries, and over found ones), classifier calls, and with ``--execute`` the executed success:
every found path driven by the controller in the sim as ``rg eval`` runs a planner trial
(:func:`execute_path`; the protocol's randomisation, the same draw for every planner on a
pair; a query without a path counts as a failure; ``--execute-planners`` limits the driving to
some planners). A progress bar runs on stderr; every finished query is a line of the ``--rows``
checkpoint, and the same command started again resumes after it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import replace

import numpy as np

OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "prism_w_handle")
PLANNERS = ("ours", "ours_first", "ompl_rrtconnect", "ompl_rrt")
"""``ours``: the service's configuration (10 restarts, robust ranking: the best of 10 paths);
``ours_first``: trees grown one after another until one connects (at most ``FIRST_MAX_TREES``,
within the budget), no robustness copies: the first path found, as OMPL returns."""
FIRST_MAX_TREES = 1000


def make_pairs(object_name: str, n: int, seed: int, feasible, min_rot_deg: float, max_rot_deg: float,
               max_shift_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``n`` grasp-feasible (start, goal) rows: start uniform in the box, goal = start turned about a
    random axis by an angle uniform in [min, max] deg and moved by up to ``max_shift_m`` per axis."""
    from rg_common.hand import WORKSPACE_HALF_EXTENT_M
    from rg_common.quat import canonical, quat_from_axis_angle_many, quat_mul_many, random_quat_many, random_unit_vectors

    rng = np.random.default_rng([seed, sum(map(ord, object_name))])
    half = np.asarray(WORKSPACE_HALF_EXTENT_M)
    starts, goals = [], []
    while len(starts) < n:
        s = np.concatenate([rng.uniform(-half, half), canonical(random_quat_many(rng, 1))[0]])
        dq = quat_from_axis_angle_many(random_unit_vectors(rng, 1),
                                       np.radians([rng.uniform(min_rot_deg, max_rot_deg)]))
        g = np.concatenate([np.clip(s[:3] + rng.uniform(-max_shift_m, max_shift_m, 3), -half, half),
                            canonical(quat_mul_many(dq, s[None, 3:]))[0]])
        if feasible(np.vstack([s, g])).all():
            starts.append(s)
            goals.append(g)
    return np.array(starts), np.array(goals)


class EdgeTest:
    """``F(a, b) > threshold`` with call and pair counts."""

    def __init__(self, scorer, object_name: str, threshold: float) -> None:
        self.scorer, self.object_name, self.threshold = scorer, object_name, threshold
        self.calls = 0

    def score(self, cloud, starts, goals):
        self.calls += 1
        return self.scorer.score(cloud, starts, goals)

    def ok(self, a: np.ndarray, b: np.ndarray) -> bool:
        return bool(self.score(self.object_name, a[None], b[None])[0] > self.threshold)


def run_ours(start: np.ndarray, goal: np.ndarray, edge: EdgeTest, feasible, budget_s: float, seed: int,
             first: bool = False) -> dict:
    from rg_common.geometry import Pose
    from rg_planner.core import PlannerConfig, plan

    cfg = replace(PlannerConfig(), timeout_s=budget_s, threshold=edge.threshold)
    if first:  # trees until one connects or the budget runs out, its path as found
        cfg = replace(cfg, restarts=FIRST_MAX_TREES, stop_after_found=1, robust_copies=0)
    t0 = time.perf_counter()
    r = plan(Pose.of(start[:3], start[3:]), Pose.of(goal[:3], goal[3:]), edge, edge.object_name, cfg, seed=seed,
             feasible=feasible)
    dt = time.perf_counter() - t0
    wps = [np.concatenate([w.position, w.quat]) for w in r.waypoints]
    return {"found": r.found, "edges": len(wps) - 1 if r.found else None, "time_s": dt, "waypoints": wps}


def _ompl_problem(edge: EdgeTest, feasible):
    from ompl import base as ob

    from rg_common.hand import WORKSPACE_HALF_EXTENT_M
    from rg_planner.core import PlannerConfig

    pcfg = PlannerConfig()
    space = ob.SE3StateSpace()
    bounds = ob.RealVectorBounds(3)
    for i, h in enumerate(WORKSPACE_HALF_EXTENT_M):
        bounds.setLow(i, -h)
        bounds.setHigh(i, h)
    space.setBounds(bounds)
    rot_weight = 1.0 / (pcfg.metric_rot_scale * math.sqrt(2.0))
    space.setSubspaceWeight(0, 1.0 / pcfg.metric_pos_scale_m)
    space.setSubspaceWeight(1, rot_weight)
    si = ob.SpaceInformation(space)

    def row(s) -> np.ndarray:
        r = s.rotation()
        return np.array([s.getX(), s.getY(), s.getZ(), r.w, r.x, r.y, r.z])

    si.setStateValidityChecker(lambda s: bool(feasible(row(s)[None])[0]))

    class ClassifierMotion(ob.MotionValidator):
        def checkMotion(self, s1, s2):  # noqa: N802 - OMPL's name
            return edge.ok(row(s1), row(s2))

    mv = ClassifierMotion(si)
    si.setMotionValidator(mv)
    si.setup()
    max_range = rot_weight * pcfg.max_extend_rot_rad / 2.0  # OMPL's SO(3) distance is half the angle
    return space, si, mv, row, max_range


def run_ompl(kind: str, start: np.ndarray, goal: np.ndarray, edge: EdgeTest, feasible, budget_s: float, seed: int) -> dict:
    from ompl import base as ob
    from ompl import geometric as og
    space, si, mv, row, max_range = _ompl_problem(edge, feasible)

    def state(p: np.ndarray):
        s = space.allocState()
        s.setXYZ(float(p[0]), float(p[1]), float(p[2]))
        r = s.rotation()
        r.w, r.x, r.y, r.z = (float(v) for v in p[3:7])
        return s

    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(state(start), state(goal), 1e-6)
    planner = og.RRTConnect(si) if kind == "ompl_rrtconnect" else og.RRT(si)
    planner.setRange(max_range)
    planner.setProblemDefinition(pdef)
    planner.setup()
    t0 = time.perf_counter()
    status = planner.solve(budget_s)
    dt = time.perf_counter() - t0
    found = bool(pdef.hasExactSolution()) and str(status) == "Exact solution"
    wps = []
    if found:
        path = pdef.getSolutionPath()
        wps = [row(path.getState(i)) for i in range(path.getStateCount())]
    return {"found": found, "edges": len(wps) - 1 if found else None, "time_s": dt, "waypoints": wps}


def execute_path(object_name: str, pair: int, start: np.ndarray, goal: np.ndarray, waypoints: list[np.ndarray],
                 seed: int) -> dict:
    """Executed success: the path's waypoints driven by the controller in the batch sim, exactly
    as ``rg eval`` runs a planner trial (``rg_lab.eval.execution.run_trial``: the evaluation
    protocol's randomisation, drawn per pair so that every planner's path meets the same
    physics; the tracked pose late and noisy; success judged on the true pose when the
    controller's run ends; no re-planning). ``success`` is None when the sim's grasp at the
    start failed (the pair says nothing about the path)."""
    from argparse import Namespace

    from rg_common.geometry import Pose
    from rg_lab.eval.execution import run_trial, trial_job
    from rg_lab.eval.protocol import FinalApproach, Randomisation
    from rg_lab.eval.trials import Trial

    def pose(row: np.ndarray) -> Pose:
        return Pose.of(row[:3], row[3:])

    def pose_dict(row: np.ndarray) -> dict:  # the planner's rows as they are (no renormalisation)
        return {"pos_m": [float(v) for v in row[:3]], "quat_wxyz": [float(v) for v in row[3:]]}

    condition = "path"  # a planner trial (not c3) whose plan is ``waypoints``, with no re-planning
    plans = {f"{condition}/{object_name}": {pair: {"found": True, "waypoints": [pose_dict(w) for w in waypoints[1:]]}}}
    args = Namespace(seed=seed, steps_per_waypoint=600, on_waypoint_failure="next", randomisation=Randomisation(),
                     final_approach=FinalApproach(enabled=False), max_replans=0)
    job = trial_job(Trial(object_name, pair, 0, condition), {object_name: {pair: (pose(start), pose(goal))}}, plans, args)
    row = run_trial(job)
    return {"success": bool(row["success"]) if row["grasp_ok"] else None, "pos_error_m": row["pos_error_m"],
            "orientation_error": row["orientation_error"], "steps": row["steps"], "termination": row["termination"]}


def summarise(rows: list[dict]) -> dict:
    found = [r for r in rows if r["found"]]
    t_all = [r["time_s"] for r in rows]
    return {"queries": len(rows), "found": len(found), "found_rate": len(found) / len(rows) if rows else math.nan,
            "edges_median": float(np.median([r["edges"] for r in found])) if found else None,
            "time_median_s": float(np.median(t_all)) if rows else None,
            "time_found_median_s": float(np.median([r["time_s"] for r in found])) if found else None,
            "classifier_calls_median": float(np.median([r["calls"] for r in rows])) if rows else None,
            **_executed(rows)}


def _executed(rows: list[dict]) -> dict:
    """Executed success over the queries (a query without a path counts as a failure; a query
    whose start the sim could not grasp is left out of the count)."""
    runs = [r for r in rows if r.get("executed") != "not run"]
    if not runs:
        return {"executed_success": None, "executed_queries": 0}
    counted = [r for r in runs if not (r["found"] and r["executed"]["success"] is None)]
    ok = sum(1 for r in counted if r["found"] and r["executed"]["success"])
    return {"executed_success": ok, "executed_queries": len(counted),
            "executed_rate": ok / len(counted) if counted else None}


def _query(kind: str, obj: str, i: int, s: np.ndarray, g: np.ndarray, scorer, feasible, a: argparse.Namespace,
           execute: bool) -> dict:
    """One planner's query on pair ``i``, and with ``execute`` its path driven in the sim."""
    edge = EdgeTest(scorer, obj, a.threshold)
    if kind.startswith("ours"):
        r = run_ours(s, g, edge, feasible, a.budget_s, a.seed + i, first=kind == "ours_first")
    else:
        r = run_ompl(kind, s, g, edge, feasible, a.budget_s, a.seed + i)
    r["calls"] = edge.calls
    if not execute:
        r["executed"] = "not run"
    elif r["found"]:
        r["executed"] = execute_path(obj, i, s, g, r["waypoints"], a.seed)
    else:
        r["executed"] = None
    del r["waypoints"]
    return r


def _run_id(a: argparse.Namespace, executed: set[str]) -> dict:
    """What a checkpointed row depends on: rows of another configuration are not reused."""
    return {"budget_s": a.budget_s, "model": a.model, "threshold": a.threshold, "balanced_scores": a.balanced_scores,
            "seed": a.seed, "pairs": a.pairs, "rot_deg": [a.min_rot_deg, a.max_rot_deg], "max_shift_m": a.max_shift_m,
            "executed": sorted(executed) if a.execute else []}


def _read_rows(path: str, run: dict) -> dict[tuple[str, int, str], dict]:
    """Finished queries of this configuration from the checkpoint (a torn last line is skipped)."""
    done: dict = {}
    if not os.path.exists(path):
        return done
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if row.pop("run", None) == run:
                done[(row.pop("object"), row.pop("pair"), row.pop("planner"))] = row
    return done


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 2)[2],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pairs", type=int, default=50, help="start/goal pairs per object (default: %(default)s)")
    p.add_argument("--objects", default=",".join(OBJECTS), help="comma-separated (default: A-E)")
    p.add_argument("--planners", default=",".join(PLANNERS), help="comma-separated from " + ", ".join(PLANNERS))
    p.add_argument("--budget-s", type=float, default=2.0, help="wall-time budget per query, every planner (default: %(default)s)")
    p.add_argument("--model", default="unified", help="classifier (default: %(default)s)")
    p.add_argument("--threshold", type=float, default=0.75)
    p.add_argument("--balanced-scores", action="store_true",
                   help="the network's class-balanced output, no prior correction (the service's --balanced-scores)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--min-rot-deg", type=float, default=45.0)
    p.add_argument("--max-rot-deg", type=float, default=135.0)
    p.add_argument("--max-shift-m", type=float, default=0.005)
    p.add_argument("--execute", action="store_true",
                   help="also drive every found path with the controller in the sim (executed success, as rg eval runs "
                        "a planner trial; ~5-20 s per path)")
    p.add_argument("--execute-planners", metavar="LIST", default=None,
                   help="with --execute: drive only these planners' paths (comma-separated; default: every planner's)")
    p.add_argument("--json", metavar="PATH", help="write the results here")
    p.add_argument("--rows", metavar="PATH", default=None,
                   help="checkpoint: one JSON line per finished query (default: the --json path + '.rows.jsonl'); a "
                        "rerun with the same arguments resumes after the last finished query (OMPL's random stream "
                        "then restarts, so a resumed run's OMPL rows are not those of an uninterrupted one)")
    a = p.parse_args(argv)
    objects = [o for o in a.objects.split(",") if o]
    planners = [x for x in a.planners.split(",") if x]
    if bad := [x for x in planners if x not in PLANNERS]:
        p.error(f"unknown planners {bad}; choose from {PLANNERS}")
    if a.pairs < 1 or not a.budget_s > 0:
        p.error("--pairs >= 1 and --budget-s > 0 required")
    executed = set(planners if a.execute_planners is None else [x for x in a.execute_planners.split(",") if x])
    if bad := executed - set(planners):
        p.error(f"--execute-planners {sorted(bad)} not among --planners")
    rows_path = a.rows or (a.json + ".rows.jsonl" if a.json else None)

    from rg_planner.core.feasible import feasibility_for
    from rg_planner.learn.model import configure_inference
    from rg_planner.learn.registry import load_scorer
    from tqdm import tqdm

    configure_inference(1)
    if any(k != "ours" for k in planners):
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_WARN)
        ou.RNG.setSeed(a.seed + 1)  # once, before any sampling: the OMPL runs are reproducible in order
    scorer = load_scorer(a.model, use_prior=not a.balanced_scores)
    results: dict = {"planners": planners, "objects": {}, "budget_s": a.budget_s, "pairs": a.pairs, "model": a.model, "balanced_scores": a.balanced_scores,
                     "threshold": a.threshold, "seed": a.seed,
                     "pairs_rule": {"min_rot_deg": a.min_rot_deg, "max_rot_deg": a.max_rot_deg, "max_shift_m": a.max_shift_m}, "machine": platform.processor() or platform.machine(),
                     "cpus": os.cpu_count(), "loadavg_before": os.getloadavg()}
    run_id = _run_id(a, executed)
    done = _read_rows(rows_path, run_id) if rows_path else {}
    bar = tqdm(total=len(objects) * a.pairs * len(planners), initial=len(done), unit="query", file=sys.stderr)
    for obj in objects:
        feasible = feasibility_for(obj)
        starts, goals = make_pairs(obj, a.pairs, a.seed, feasible, a.min_rot_deg, a.max_rot_deg, a.max_shift_m)
        per: dict[str, list[dict]] = {k: [] for k in planners}
        for i, (s, g) in enumerate(zip(starts, goals)):
            for kind in planners:  # interleaved: the machine's load hits every planner alike
                if (r := done.get((obj, i, kind))) is None:
                    r = _query(kind, obj, i, s, g, scorer, feasible, a, execute=a.execute and kind in executed)
                    if rows_path:
                        with open(rows_path, "a") as f:
                            f.write(json.dumps({"run": run_id, "object": obj, "pair": i,
                                                "planner": kind, **r}) + "\n")
                    bar.update()
                per[kind].append(r)
        results["objects"][obj] = {k: summarise(v) for k, v in per.items()}
        results.setdefault("queries", {})[obj] = {k: [{"found": r["found"], "edges": r["edges"], "time_s": round(r["time_s"], 4),
                                                      "calls": r["calls"], "executed": r["executed"]} for r in v]
                                                  for k, v in per.items()}
        results["objects"][obj]["rotation_deg_median"] = float(np.median(np.degrees(
            2 * np.arccos(np.clip(np.abs(np.sum(starts[:, 3:] * goals[:, 3:], axis=1)), 0, 1)))))
        line = "  ".join(f"{k}: {v['found']}/{v['queries']} found, {v['edges_median']} edges, "
                         f"median {v['time_median_s']:.3f} s (found {v['time_found_median_s'] or math.nan:.3f} s)"
                         + (f", executed {v['executed_success']}/{v['executed_queries']}" if v["executed_queries"] else "")
                         for k, v in results["objects"][obj].items() if isinstance(v, dict))
        print(f"{obj}: {line}", flush=True)
    bar.close()
    results["loadavg_after"] = os.getloadavg()
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
