"""Running the ablation's trials in the batch sim, in worker processes (one ``HandSim`` each),
with the controller service's own waypoint executor (``WaypointPolicy``)."""

from __future__ import annotations

import argparse
import multiprocessing as mp
from dataclasses import asdict

from rg_common.geometry import Pose, pose_errors

from .trials import REPEAT_SEED_STRIDE, Trial, friction_scale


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


def run_trial(job: dict) -> dict:
    from rg_controller.core import ControllerConfig
    from rg_controller.core.execution import ExecutionConfig
    from rg_controller.policy import WaypointPolicy
    from rg_lab.batch import EpisodeSpec, run_episode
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




def map_trials(jobs: list[dict], processes: int):
    if processes <= 1:
        yield from map(run_trial, jobs)
        return
    with mp.get_context("spawn").Pool(processes) as pool:
        yield from pool.imap_unordered(run_trial, jobs, chunksize=1)
