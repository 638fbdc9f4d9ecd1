"""Planning the ablation's paths once per (object, pair, condition), in worker processes that
each hold one copy of the model; and the check that a results folder may be resumed."""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from pathlib import Path

from rg_common.geometry import Pose

from .trials import UNIFIED


# ------------------------------------------------------------------ planning
def condition_model(obj: str, condition: str) -> str:
    """The shipped model a planner condition uses for ``obj``."""
    from rg_planner.learn.registry import model_for_object

    model = UNIFIED if condition == "c2" else model_for_object(obj)
    if model is None:
        raise RuntimeError(f"no per-object model for {obj}")
    return model


def model_sha256(model: str) -> str:
    from rg_lab.train.card import file_sha256
    from rg_planner.learn.registry import model_path

    return file_sha256(model_path(model))


PLAN_FEASIBILITY = "candidates+steps"
"""How the plans were screened for grasp feasibility (recorded in every plan; plans made
without it, before this field existed, are not resumed)."""


def check_resumable(out: Path, settings: dict, plans: dict) -> str | None:
    """Why the trials in ``out`` cannot be resumed with these settings and models (None: they can)."""
    path = out / "settings.json"
    if path.exists():
        old = json.loads(path.read_text())
        for k in ("pairs", "repeats", "steps_per_waypoint", "seed", "quick", "randomisation", "final_approach",
                  "max_replans"):
            if k in settings and old.get(k) != settings[k]:
                return f"{path} was made with {k}={old[k]!r}, this run has {settings[k]!r}"
        # folders from before the option existed planned once per pair
        if old.get("plan_per_repeat", False) != settings.get("plan_per_repeat", False):
            return (f"{path} was made with plan_per_repeat={old.get('plan_per_repeat', False)!r}, "
                    f"this run has {settings.get('plan_per_repeat', False)!r}")
        if "physics" in settings:  # folders from before it was recorded: the same step, the 2 N grasp
            from rg_lab.data.datagen import GRASP_FORCE_KEY, physics_matches

            recorded = old.get("physics") or {k: v for k, v in settings["physics"].items() if k != GRASP_FORCE_KEY}
            if not physics_matches(recorded, settings["physics"]):
                return f"{path} was made with physics {recorded!r}, this run has {settings['physics']!r}"
        for k in ("controller_overrides", "planner_overrides"):  # absent: none
            if (old.get(k) or {}) != (settings.get(k) or {}):
                return f"{path} was made with {k}={old.get(k) or {}!r}, this run has {settings.get(k) or {}!r}"
        # folders from before the option existed re-planned only from inside the workspace box
        if old.get("replan_outside_mm", 0.0) != settings.get("replan_outside_mm", 0.0):
            return (f"{path} was made with replan_outside_mm={old.get('replan_outside_mm', 0.0)!r}, "
                    f"this run has {settings.get('replan_outside_mm', 0.0)!r}")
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
        if paths[0].get("feasibility") != PLAN_FEASIBILITY:
            return (f"the {cond} plans for {obj} were made without the planner's grasp-feasibility test "
                    f"(feasibility={paths[0].get('feasibility')!r}, this code: {PLAN_FEASIBILITY!r})")
        if (paths[0].get("planner_overrides") or {}) != (settings.get("planner_overrides") or {}):
            return (f"the {cond} plans for {obj} were made with planner overrides "
                    f"{paths[0].get('planner_overrides') or {}!r}, this run has {settings.get('planner_overrides') or {}!r}")
        if paths[0].get("timeout_s") != settings["plan_timeout_s"]:
            return f"the {cond} plans for {obj} were made with a {paths[0].get('timeout_s')} s planning budget"
    return None


REPEAT_SEED_STRIDE = 1000
"""Planner seed of (pair i, repeat r) with a plan per repeat: ``i + REPEAT_SEED_STRIDE * r``;
repeat 0 keeps seed ``i``, the seed of the pair's one plan otherwise."""


def plans_per_pair(args) -> int:
    """How many plans each pair of a run gets: one, or with ``--plan-per-repeat`` one per repeat."""
    return int(args.repeats) if getattr(args, "plan_per_repeat", False) else 1


def plan_index(pair: int, repeat: int, per_pair: int) -> int:
    """Where trial (pair, repeat)'s plan sits in a condition's list of plans, ``per_pair`` plans
    per pair (:func:`plans_per_pair`), pair-major: the pair's one plan, or its repeat's."""
    return pair * per_pair + (repeat if per_pair > 1 else 0)


def plan_paths(obj: str, pairs: list[tuple[Pose, Pose]], condition: str, timeout_s: float,
               scorer=None, model: str | None = None, sha: str = "", processes: int = 1,
               balanced_scores: bool = False, planner_overrides: dict | None = None,
               per_pair: int = 1) -> list[dict]:
    """Waypoints (without the start) for a planner condition, planned in ``processes`` worker
    processes (one torch thread and one copy of the model each): one plan per pair (planner
    seed = the pair's index), or with ``per_pair`` > 1 one per (pair, repeat), pair-major (seeds
    :data:`REPEAT_SEED_STRIDE`; :func:`plan_index` finds a trial's). ``scorer``: injected
    instead of the condition's shipped model (in this process; for tests). ``planner_overrides``:
    ``PlannerConfig`` fields other than the defaults (recorded in every plan)."""
    overrides = dict(planner_overrides or {})
    jobs = [(obj, i + REPEAT_SEED_STRIDE * r, start.to_dict(), goal.to_dict(), timeout_s, overrides)
            for i, (start, goal) in enumerate(pairs) for r in range(max(1, per_pair))]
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
    return [{"model": model, "model_sha256": sha, "balanced_scores": balanced_scores,
             **({"planner_overrides": overrides} if overrides else {}), **r} for r in results]


def planner_config(timeout_s: float, overrides: dict | None = None):
    """The planner's defaults with the run's budget and ``PlannerConfig`` overrides."""
    from rg_planner.core import PlannerConfig

    return PlannerConfig(**{**(overrides or {}), "timeout_s": timeout_s})


def parse_planner_overrides(items: list[str]) -> dict:
    """``name=value`` pairs into typed ``PlannerConfig`` overrides (``--planner-set``; ``none``
    for None; the budget is ``--plan-timeout-s``)."""
    from rg_planner.core import PlannerConfig

    from .overrides import parse_config_overrides

    return parse_config_overrides(PlannerConfig, items, "--planner-set", exclude=("timeout_s",))


_PLANNER: dict = {}


def _init_planner(model: str, balanced_scores: bool = False) -> None:
    import torch
    from rg_planner.learn.registry import load_scorer

    torch.set_num_threads(1)
    _PLANNER["scorer"] = load_scorer(model, use_prior=not balanced_scores)


def _plan_one(job: tuple) -> dict:
    from rg_planner.core import plan
    from rg_planner.core.feasible import feasibility_for  # as the planner service plans (feasible_candidates)

    obj, seed, start, goal, timeout_s, overrides = job
    start = Pose.of(start["pos_m"], start["quat_wxyz"])
    goal = Pose.of(goal["pos_m"], goal["quat_wxyz"])
    t0 = time.perf_counter()
    res = plan(start, goal, _PLANNER["scorer"], obj, planner_config(timeout_s, overrides), seed=seed,
               feasible=feasibility_for(obj))
    wall = time.perf_counter() - t0
    wps = [w.to_dict() for w in res.waypoints[1:]] if res.found else [goal.to_dict()]
    return {"found": bool(res.found), "waypoints": wps, "planning_time_s": wall, "timeout_s": timeout_s, "seed": seed,
            "feasibility": PLAN_FEASIBILITY,
            "timed_out": bool(res.timed_out),
            "edge_scores": [float(x) for x in res.edge_scores]}
