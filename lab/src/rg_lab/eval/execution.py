"""Running the ablation's trials in the batch sim, in worker processes (one ``HandSim`` each),
with the controller service's own waypoint executor (``WaypointPolicy``), under the
evaluation protocol (:mod:`rg_lab.eval.protocol`)."""

from __future__ import annotations

import argparse
import multiprocessing as mp
from dataclasses import asdict

from rg_common.geometry import Pose, pose_errors

from .planning import plan_index, plans_per_pair
from .protocol import (TRACKED_REACH_MARGIN, FinalApproach, FinalErrorPolicy, Perturbation, Randomisation, TrackedPoseModel,
                       apply_physics)
from .trials import Trial, trial_perturbation


# ------------------------------------------------------------------ execution (worker processes)
_SIM: dict = {}
REPLAN_PATH_ALLOWANCE = 10
"""Waypoints a re-planned path may add, for the episode's step budget (the run itself ends on
its own rules; this only sizes the batch episode)."""


def run_trial(job: dict) -> dict:
    """One trial in this process's ``HandSim`` under the protocol (:mod:`rg_lab.eval.protocol`):
    the perturbation applied, the tracked pose fed to the controller, success judged on the
    truth when the controller's own run ends, final errors where it ends by itself (a run the
    budget cut short goes on until no progress)."""
    from rg_controller.core import ControllerConfig
    from rg_controller.core.execution import ExecutionConfig
    from rg_controller.policy import WaypointPolicy
    from rg_lab.batch import EpisodeSpec, run_episode
    from rg_sim.sim import GraspConfig, HandSim

    sim = _SIM.get("sim")
    if sim is None:
        sim = _SIM["sim"] = HandSim(job["object"])
    sim.load(job["object"])
    randomisation = Randomisation.from_dict(job["randomisation"])
    approach = FinalApproach(**job["final_approach"])
    p = Perturbation(**job["perturbation"])
    restore = apply_physics(sim, p)
    try:
        start = Pose.of(job["start"]["pos_m"], job["start"]["quat_wxyz"])
        goal = Pose.of(job["goal"]["pos_m"], job["goal"]["quat_wxyz"])
        wps = tuple(Pose.of(w["pos_m"], w["quat_wxyz"]) for w in job["waypoints"])
        margin = {"reach_margin": TRACKED_REACH_MARGIN} if randomisation.tracked else {}
        cfg = ControllerConfig(**{**margin, **job.get("controller", {}), "max_steps": job["steps_per_waypoint"]})
        replan = job.get("replan") if job["condition"] != "c3" else None
        execution = ExecutionConfig(job["on_waypoint_failure"], max_replans=replan["max_replans"] if replan else 0,
                                    replan_outside_m=replan.get("outside_mm", 0.0) / 1000 if replan else 0.0)
        planner = _replanner(job["object"], goal, replan, seed=p.seed) if replan and replan["max_replans"] else None
        run = WaypointPolicy(wps, cfg, execution=execution, object_name=job["object"], planner=planner)
        tracked = TrackedPoseModel.of(randomisation, sim.control_period_s, p.seed)
        policy = FinalErrorPolicy(run, goal, cfg, job["object"], tracked, approach)
        # every re-plan may add a path of up to REPLAN_PATH_ALLOWANCE waypoints to drive
        replan_steps = execution.max_replans * REPLAN_PATH_ALLOWANCE * job["steps_per_waypoint"]
        budget = job["steps_per_waypoint"] * len(wps) + 1 + replan_steps + (approach.cap_steps + 1 if approach.enabled else 0)
        grasp = GraspConfig(pivot_noise_rad=randomisation.pivot_noise_rad)
        traj = run_episode(sim, EpisodeSpec(job["object"], start, seed=p.seed, steps=budget), policy, grasp)
    finally:
        restore()
    final = Pose.of(traj.object_pos_m[-1], traj.object_quat_wxyz[-1])
    fe_p, fe_q = pose_errors(goal, final)
    e_p, e_q = policy.outcome_errors if policy.outcome_errors is not None else (fe_p, fe_q)
    row = {k: job[k] for k in ("key", "object", "pair", "repeat", "condition", "plan_found")}
    row.update({"friction_scale": p.friction_scale, "mass_scale": p.mass_scale, "sim_seed": p.seed,
                "grasp_ok": traj.grasp_ok, "pos_error_m": e_p, "orientation_error": e_q, "steps": run.total_steps,
                "termination": run.termination.value, "waypoints_reached": run.reached_waypoints,
                "waypoints_passed": run.passed_waypoints,
                "episodes": [[i, t.value, n] for i, t, n in run.outcomes],
                "replans": run.run.replans, "waypoint_status": [st.value for st in run.run.waypoint_status()],
                "waypoints": len(run.run.waypoints), "planned_waypoints": len(wps), "success": bool(e_p < 0.005 and e_q < 0.05),
                "final_pos_error_m": fe_p, "final_orientation_error": fe_q, "approach_steps": policy.approach_steps,
                "approach_termination": policy.approach_termination,
                "contact_lost_share": policy.contacts.share(), "contact_lost_share_early": policy.contacts.share_early(),
                "final": final.to_dict()})
    if job.get("keep_trajectory"):
        row["trajectory"] = {"pos_m": traj.object_pos_m[::2].tolist(), "quat_wxyz": traj.object_quat_wxyz[::2].tolist(),
                             "joints": traj.joint_positions[::2].tolist()}
    return row


def _replanner(obj: str, goal: Pose, replan: dict, seed: int):
    """Closed loop in the batch sim: a new path from the current pose with the condition's
    model (loaded once per worker process), as the controller service asks ``srv/plan``. The
    sim does not advance while it plans (the service's hand holds its targets meanwhile)."""
    from rg_common import hand

    from .planning import _PLANNER, _init_planner, planner_config

    def planner(pose: Pose):
        from rg_planner.core import plan
        from rg_planner.core.feasible import feasibility_for

        if not hand.in_workspace(pose.position):  # the run gives a start inside the box
            return None
        if _PLANNER.get("loaded") != (replan["model"], replan["balanced_scores"]):
            _init_planner(replan["model"], replan["balanced_scores"])
            _PLANNER["loaded"] = (replan["model"], replan["balanced_scores"])
        cfg = planner_config(replan["timeout_s"], replan.get("planner_overrides"))
        res = plan(pose, goal, _PLANNER["scorer"], obj, cfg, seed=seed, feasible=feasibility_for(obj))
        return tuple(res.waypoints[1:]) if res.found else None

    return planner


def trial_job(t: Trial, pairs_by_obj: dict, plans: dict, args: argparse.Namespace, keep_trajectory: bool = False) -> dict:
    """Everything a worker needs to run trial ``t`` (plain data: it goes to another process).
    ``args`` gives ``seed``, ``steps_per_waypoint``, ``on_waypoint_failure`` and optionally
    ``randomisation`` (a :class:`Randomisation`, default the protocol's), ``final_approach`` and
    ``controller_overrides`` (``ControllerConfig`` fields)."""
    start, goal = pairs_by_obj[t.object][t.pair]
    if t.condition == "c3":
        p = {"found": False, "waypoints": [goal.to_dict()]}
    else:
        p = plans[f"{t.condition}/{t.object}"][plan_index(t.pair, t.repeat, plans_per_pair(args))]
    randomisation = getattr(args, "randomisation", None) or Randomisation()
    approach = getattr(args, "final_approach", None) or FinalApproach()
    return {"key": t.key, **asdict(t), "start": start.to_dict(), "goal": goal.to_dict(),
            "waypoints": p["waypoints"], "plan_found": bool(p["found"]),
            "randomisation": randomisation.to_dict(), "final_approach": asdict(approach),
            "perturbation": asdict(trial_perturbation(randomisation, t.object, t.pair, t.repeat, args.seed)),
            "steps_per_waypoint": args.steps_per_waypoint, "on_waypoint_failure": args.on_waypoint_failure,
            "controller": dict(getattr(args, "controller_overrides", None) or {}), "keep_trajectory": keep_trajectory,
            "replan": None if t.condition == "c3" else {
                "max_replans": int(getattr(args, "max_replans", 0)), "model": p.get("model"),
                "outside_mm": float(getattr(args, "replan_outside_mm", 0.0)),
                "balanced_scores": bool(getattr(args, "balanced_scores", False)), "timeout_s": float(getattr(args, "plan_timeout_s", 30.0)),
                "planner_overrides": dict(getattr(args, "planner_overrides", None) or {})}}


def map_trials(jobs: list[dict], processes: int):
    if processes <= 1:
        yield from map(run_trial, jobs)
        return
    with mp.get_context("spawn").Pool(processes) as pool:
        yield from pool.imap_unordered(run_trial, jobs, chunksize=1)
