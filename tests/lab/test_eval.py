"""``rg eval --quick``: the ablation command end to end at CI size."""

from __future__ import annotations

import pytest
import csv
import json
import math
import subprocess
import sys


@pytest.mark.slow
def test_eval_quick_writes_table_figure_and_recordings_and_resumes(tmp_path):
    out = tmp_path / "ablation"
    cmd = [sys.executable, "-m", "rg_stack", "eval", "--quick", "--processes", "1", "--out", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    # E (unseen) has no per-object model: no condition 1 for it
    assert {(r["object"], r["condition"]) for r in rows} == {
        ("cube", "c1"), ("cube", "c2"), ("cube", "c3"), ("prism_w_handle", "c2"), ("prism_w_handle", "c3")}
    for r in rows:
        assert r["grasp_ok"] and 0 < r["steps"] <= 150 * r["waypoints"]
        assert r["success"] == (r["pos_error_m"] < 0.005 and r["orientation_error"] < 0.05)
        assert r["condition"] != "c3" or r["waypoints"] == 1  # straight to the goal
    plans = json.loads((out / "plans.json").read_text())
    assert plans["c1/cube"][0]["model"] == "cube" and plans["c2/prism_w_handle"][0]["model"] == "unified"
    for key in ("c1/cube", "c2/cube", "c2/prism_w_handle"):
        p = plans[key][0]
        assert len(p["model_sha256"]) == 64
        if p["found"]:  # the path ends at the goal
            assert p["waypoints"][-1] == plans[f"pairs/{key.split('/')[1]}"][0][1]
    table = list(csv.DictReader((out / "results.csv").open()))
    assert len(table) == 5 and {t["label"] for t in table} == {"A", "E"}
    assert (out / "fig6.png").stat().st_size > 10_000
    assert (out / "trial_cube_c3.rrd").exists() and (out / "trial_cube_c2.rrd").exists()
    assert "| A cube | c3 | 1 |" in (out / "summary.md").read_text()
    # resumable: a second run finds every trial done and runs none
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "5 trials done, 0 to run" in again.stdout, again.stdout + again.stderr
    # ... but plans made with other weights are not mixed with this model's
    plans["c2/cube"][0]["model_sha256"] = "0" * 64
    (out / "plans.json").write_text(json.dumps(plans))
    stale = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert stale.returncode == 2 and "cannot resume" in stale.stdout and "c2 plans for cube" in stale.stdout


def test_plan_paths_records_found_paths_ending_at_the_goal():
    """A planner condition's plans as the trials use them: without the start, ending at the
    goal, with the edge scores (an always-reachable scorer, so every pair has a path)."""
    from rg_common.geometry import Pose, quat_from_axis_angle
    from rg_planner.core.scorer import ConstantScorer
    from rg_lab.eval.planning import plan_paths

    start = Pose.identity()
    goal = Pose.of([0.004, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], 1.0))
    plans = plan_paths("cube", [(start, goal)], "c2", 3.0, scorer=ConstantScorer(1.0), model="const", sha="x")
    (p,) = plans
    assert p["found"] and p["model"] == "const" and p["waypoints"][-1] == goal.to_dict()
    assert p["waypoints"][0] != start.to_dict() and len(p["edge_scores"]) == len(p["waypoints"])
    assert all(s == 1.0 for s in p["edge_scores"])


def test_a_plan_per_repeat_gives_each_repeat_its_own_seeded_plan():
    """--plan-per-repeat: pairs x repeats plans, pair-major, repeat 0 on the pair's own seed (the
    one plan it gets otherwise), the other repeats on other seeds, so their paths differ (a
    120-degree turn no single edge of the threshold scorer covers: the RRT's path depends on it)."""
    from rg_common.geometry import Pose, quat_from_axis_angle
    from rg_planner.core.scorer import ThresholdScorer
    from rg_lab.eval.planning import REPEAT_SEED_STRIDE, plan_index, plan_paths

    pairs = [(Pose.identity(), Pose.of([0.004, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], math.radians(120))))] * 2
    scorer = ThresholdScorer(max_rot_rad=math.radians(50.0), max_pos_m=0.01)
    once = plan_paths("cube", pairs, "c2", 5.0, scorer=scorer, model="thr", sha="x")
    each = plan_paths("cube", pairs, "c2", 5.0, scorer=scorer, model="thr", sha="x", per_pair=3)
    assert [p["seed"] for p in once] == [0, 1]
    assert [p["seed"] for p in each] == [0, REPEAT_SEED_STRIDE, 2 * REPEAT_SEED_STRIDE,
                                         1, 1 + REPEAT_SEED_STRIDE, 1 + 2 * REPEAT_SEED_STRIDE]
    assert all(p["found"] for p in each)
    for pair in range(2):
        assert each[plan_index(pair, 0, 3)]["waypoints"] == once[plan_index(pair, 0, 1)]["waypoints"]
    paths = {json.dumps(p["waypoints"]) for p in each[:3]}
    assert len(paths) > 1, "the repeats of a pair were given the same plan"
    # the trial of (pair 1, repeat 2) drives its own plan
    from argparse import Namespace

    from rg_lab.eval.execution import trial_job
    from rg_lab.eval.trials import Trial

    args = Namespace(seed=0, steps_per_waypoint=600, on_waypoint_failure="next", repeats=3, plan_per_repeat=True)
    job = trial_job(Trial("cube", 1, 2, "c2"), {"cube": pairs}, {"c2/cube": each}, args)
    assert job["waypoints"] == each[5]["waypoints"]
    args.plan_per_repeat = False
    assert trial_job(Trial("cube", 1, 2, "c2"), {"cube": pairs}, {"c2/cube": once}, args)["waypoints"] == once[1]["waypoints"]


def test_a_folder_planned_once_per_pair_is_not_resumed_with_a_plan_per_repeat(tmp_path):
    from rg_lab.eval.planning import check_resumable

    settings = {"pairs": 5, "repeats": 5, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 30.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    (tmp_path / "settings.json").write_text(json.dumps(settings))
    assert "plan_per_repeat=False" in check_resumable(tmp_path, {**settings, "plan_per_repeat": True}, {})
    assert check_resumable(tmp_path, settings, {}) is None


def test_a_planner_success_is_simulated_again_and_recorded_with_its_waypoints(tmp_path):
    """Fig. 7 recordings: the successful planner trial is re-run (same seeds) and written with
    the object's trajectory and the planned waypoints."""
    import argparse

    from rerun.chunk import RrdReader
    from rg_common.geometry import Pose, quat_from_axis_angle
    from rg_planner.core.scorer import ConstantScorer
    from rg_lab.eval.evaluate import record_planner_successes
    from rg_lab.eval.planning import plan_paths

    start = Pose.identity()
    goal = Pose.of([0.003, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], 0.4))
    plans = {"c2/cube": plan_paths("cube", [(start, goal)], "c2", 3.0, scorer=ConstantScorer(1.0), model="const")}
    rows = [{"object": "cube", "condition": "c2", "pair": 0, "repeat": 0, "plan_found": True, "success": True},
            {"object": "cube", "condition": "c3", "pair": 0, "repeat": 0, "plan_found": False, "success": True}]
    args = argparse.Namespace(seed=0, steps_per_waypoint=30, on_waypoint_failure="next")
    written = record_planner_successes(rows, {"cube": [(start, goal)]}, plans, args, tmp_path)
    assert written == [tmp_path / "trial_cube_c2_success.rrd"]
    paths = {str(c.entity_path) for c in RrdReader(str(written[0])).stream().to_chunks()}
    assert {"/waypoints", "/object", "/trajectory"} <= paths, paths
    # already there: not simulated again
    assert record_planner_successes(rows, {"cube": [(start, goal)]}, plans, args, tmp_path) == []


def test_plans_made_with_other_score_semantics_are_not_resumed(tmp_path):
    from rg_lab.eval.planning import PLAN_FEASIBILITY, check_resumable, model_sha256

    plans = {"c2/cube": [{"model": "unified", "model_sha256": model_sha256("unified"), "balanced_scores": False,
                          "timeout_s": 30.0, "feasibility": PLAN_FEASIBILITY}]}
    settings = {"pairs": 5, "repeats": 5, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 30.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    assert check_resumable(tmp_path, settings, plans) is None
    assert "balanced_scores" in check_resumable(tmp_path, {**settings, "balanced_scores": True}, plans)
    assert "30.0 s planning budget" in check_resumable(tmp_path, {**settings, "plan_timeout_s": 10.0}, plans)
    del plans["c2/cube"][0]["feasibility"]  # planned before rg eval used the service's feasibility test
    assert "grasp-feasibility" in check_resumable(tmp_path, settings, plans)


def test_eval_plans_only_waypoints_the_hand_can_hold():
    """rg eval plans as the planner service does: candidates and tree steps screened by the
    grasp-feasibility test, so every intermediate waypoint is a pose the open hand can hold (a
    scorer that accepts only short edges, so a mug quarter turn needs several waypoints)."""
    import numpy as np
    from rg_common.contact_geometry import object_shape
    from rg_common.geometry import Pose, quat_from_axis_angle
    from rg_planner.core import ThresholdScorer
    from rg_planner.core.feasible import GraspFeasibility
    from rg_lab.eval.planning import plan_paths

    pairs = [(Pose.identity(), Pose.of([0.0, 0.004, 0.0], quat_from_axis_angle(axis, np.pi / 2)))
             for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1])]
    plans = plan_paths("mug", pairs, "c2", 20.0, scorer=ThresholdScorer(), model="threshold")
    middle = np.array([w["pos_m"] + w["quat_wxyz"] for p in plans if p["found"] for w in p["waypoints"][:-1]])
    assert sum(p["found"] for p in plans) >= 2 and len(middle) >= 4
    assert GraspFeasibility(object_shape("mug"))(middle).all()


def test_trials_run_with_another_waypoint_failure_mode_are_not_resumed(tmp_path):
    import json

    from rg_lab.eval.planning import check_resumable

    settings = {"pairs": 5, "repeats": 5, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 30.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    (tmp_path / "settings.json").write_text(json.dumps({**settings, "on_waypoint_failure": "goal"}))
    assert "on_waypoint_failure='goal'" in check_resumable(tmp_path, settings, {})
    # a folder from before the option existed ended trials at the first unreached waypoint
    old = {k: v for k, v in settings.items() if k != "on_waypoint_failure"}
    (tmp_path / "settings.json").write_text(json.dumps(old))
    assert "on_waypoint_failure='stop'" in check_resumable(tmp_path, settings, {})
    assert check_resumable(tmp_path, {**settings, "on_waypoint_failure": "stop"}, {}) is None


def test_trials_run_with_another_replan_rule_are_not_resumed(tmp_path):
    """Folders from before --replan-outside-mm re-planned only from inside the workspace box (0)."""
    import json

    from rg_lab.eval.planning import check_resumable

    settings = {"pairs": 5, "repeats": 5, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 30.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    (tmp_path / "settings.json").write_text(json.dumps(settings))
    assert "replan_outside_mm=0.0" in check_resumable(tmp_path, {**settings, "replan_outside_mm": 10.0}, {})
    assert check_resumable(tmp_path, {**settings, "replan_outside_mm": 0.0}, {}) is None
    (tmp_path / "settings.json").write_text(json.dumps({**settings, "replan_outside_mm": 10.0}))
    assert "replan_outside_mm=10.0" in check_resumable(tmp_path, settings, {})


def test_trials_simulated_with_another_grasp_force_are_not_resumed(tmp_path):
    """A folder from before the physics were recorded was made with the 2 N grasp."""
    import json

    from rg_lab.data.datagen import GRASP_FORCE_KEY, sim_physics
    from rg_lab.eval.planning import check_resumable

    settings = {"pairs": 5, "repeats": 5, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 30.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    now = sim_physics()
    at = lambda force: {**now, GRASP_FORCE_KEY: force}  # noqa: E731
    (tmp_path / "settings.json").write_text(json.dumps(settings))  # no physics recorded: 2 N
    assert "physics" in check_resumable(tmp_path, {**settings, "physics": at(4.0)}, {})
    assert check_resumable(tmp_path, {**settings, "physics": at(2.0)}, {}) is None
    (tmp_path / "settings.json").write_text(json.dumps({**settings, "physics": at(4.0)}))
    assert check_resumable(tmp_path, {**settings, "physics": at(4.0)}, {}) is None
    assert "physics" in check_resumable(tmp_path, {**settings, "physics": at(3.0)}, {})


@pytest.mark.slow
def test_a_planner_trial_replans_from_where_the_object_is(monkeypatch):
    """Closed loop in the evaluation: a planned waypoint out of the hand's reach fails, the
    trial asks the planner (here an always-reachable scorer: every edge it tries is accepted) from
    the current pose, and the new path's waypoints and the goal are reached."""
    import argparse

    from rg_common.geometry import Pose, quat_from_axis_angle
    from rg_planner.core.scorer import ConstantScorer
    from rg_lab.eval import planning
    from rg_lab.eval.execution import run_trial, trial_job
    from rg_lab.eval.protocol import NOMINAL
    from rg_lab.eval.trials import Trial

    start, goal = Pose.identity(), Pose.of([0.002, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], 0.3))
    out_of_reach = Pose.of([0.035, 0.0, -0.01], [1, 0, 0, 0])
    plans = {"c2/cube": [{"found": True, "model": "const", "waypoints": [out_of_reach.to_dict(), goal.to_dict()]}]}
    monkeypatch.setitem(planning._PLANNER, "scorer", ConstantScorer(1.0))
    monkeypatch.setitem(planning._PLANNER, "loaded", ("const", False))
    args = argparse.Namespace(seed=0, steps_per_waypoint=300, on_waypoint_failure="next", randomisation=NOMINAL,
                              max_replans=1, plan_timeout_s=3.0, balanced_scores=False)
    row = run_trial(trial_job(Trial("cube", 0, 0, "c2"), {"cube": [(start, goal)]}, plans, args))
    status = row["waypoint_status"]
    assert row["replans"] == 1 and status[0] == "replanned" and set(status[1:]) == {"reached"}, row
    assert row["success"] and row["termination"] == "reached"
    # open loop (no re-plans): the same waypoint is passed instead
    args.max_replans = 0
    row = run_trial(trial_job(Trial("cube", 0, 0, "c2"), {"cube": [(start, goal)]}, plans, args))
    assert row["replans"] == 0 and row["waypoint_status"] == ["passed", "reached"], row


def test_fisher_comparisons_match_the_hypergeometric_closed_form():
    """c1 8/20 against c3 2/20 on the same B-D trials: the one-sided p is P(X >= 8) for X
    hypergeometric (40 trials, 10 successes, 20 drawn), the two-sided p sums every table no
    likelier than the observed one; a failed grasp and a trial run under one condition only are
    not counted; the cube never is."""
    from math import comb

    from rg_lab.eval.report import fisher_comparisons, markdown

    rows = []
    for i in range(20):
        obj = ("cube_w_opening", "mug", "rectangular", "prism_w_handle")[i % 4]
        if obj == "prism_w_handle":
            obj = "rectangular"
        for c, wins in (("c1", 8), ("c3", 2)):
            rows.append({"key": f"{obj}/{i}/0/{c}", "object": obj, "condition": c, "grasp_ok": True, "success": i < wins})
    rows.append({"key": "mug/90/0/c1", "object": "mug", "condition": "c1", "grasp_ok": True, "success": True})
    rows.append({"key": "mug/91/0/c1", "object": "mug", "condition": "c1", "grasp_ok": False, "success": True})
    rows.append({"key": "mug/91/0/c3", "object": "mug", "condition": "c3", "grasp_ok": False, "success": False})
    rows += [{"key": f"cube/{i}/0/{c}", "object": "cube", "condition": c, "grasp_ok": True, "success": c == "c3"}
             for i in range(5) for c in ("c1", "c3")]
    for r in rows:
        r.update(pos_error_m=0.01, orientation_error=0.1, steps=100)
    tests = {(t["group"], t["a"], t["b"]): t for t in fisher_comparisons(rows)}
    t = tests[("B-D", "c1", "c3")]
    assert (t["trials"], t["success_a"], t["success_b"]) == (20, 8, 2)
    pmf = lambda x: comb(10, x) * comb(30, 20 - x) / comb(40, 20)  # noqa: E731
    assert t["p_a_better"] == pytest.approx(sum(pmf(x) for x in range(8, 11)), rel=1e-9)
    observed = pmf(8)
    assert t["p_two_sided"] == pytest.approx(sum(pmf(x) for x in range(11) if pmf(x) <= observed * (1 + 1e-7)), rel=1e-9)
    assert t["p_two_sided"] < 0.07 and tests[("B-E", "c1", "c3")]["trials"] == 20
    assert "| B-D | c1 vs c3 | 20 | 8 vs 2 |" in markdown([], {}, rows)


def test_planner_overrides_are_parsed_used_recorded_and_not_mixed(tmp_path):
    """``--planner-set``: typed PlannerConfig overrides (a bad name or value refused), used by
    the plans (without the direct start -> goal check, Algorithm 1 as written, an
    always-reachable scorer's one-edge path becomes a path through at least one tree node),
    recorded in each plan, and a folder planned with other overrides is not resumed."""
    from rg_common.geometry import Pose, quat_from_axis_angle
    from rg_planner.core.scorer import ConstantScorer
    from rg_lab.eval.planning import check_resumable, model_sha256, parse_planner_overrides, plan_paths

    assert parse_planner_overrides(["max_extend_rot_rad=1.0", "restarts=3", "shortcut=false",
                                    "max_path_edges=none"]) == {
        "max_extend_rot_rad": 1.0, "restarts": 3, "shortcut": False, "max_path_edges": None}
    for bad in (["no_such_field=1"], ["max_extend_rot_rad=-1"], ["restarts"], ["timeout_s=3"]):
        with pytest.raises(SystemExit, match="--planner-set"):
            parse_planner_overrides(bad)
    # --set goes through the same parser, typed from ControllerConfig's defaults
    from rg_lab.eval.primitive_steps import parse_overrides

    assert parse_overrides(["contact_loss_steps=5", "contact_model=sphere", "contact_ik=0", "reach_margin=0.1"]) == {
        "contact_loss_steps": 5, "contact_model": "sphere", "contact_ik": False, "reach_margin": 0.1}
    for bad in (["no_such_field=1"], ["contact_loss_steps=many"]):
        with pytest.raises(SystemExit, match="--set"):
            parse_overrides(bad)

    start = Pose.identity()
    goal = Pose.of([0.004, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], 1.0))
    overrides = {"direct_connect_first": False, "shortcut": False}
    (free,) = plan_paths("cube", [(start, goal)], "c2", 10.0, scorer=ConstantScorer(1.0), model="const", sha="x")
    (faithful,) = plan_paths("cube", [(start, goal)], "c2", 10.0, scorer=ConstantScorer(1.0), model="const", sha="x",
                             planner_overrides=overrides)
    assert len(free["waypoints"]) == 1 and "planner_overrides" not in free
    assert faithful["found"] and len(faithful["waypoints"]) >= 2 and faithful["planner_overrides"] == overrides
    assert faithful["waypoints"][-1] == goal.to_dict()

    settings = {"pairs": 1, "repeats": 1, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 10.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    faithful = {**faithful, "model": "unified", "feasibility": "candidates+steps", "model_sha256": model_sha256("unified")}
    assert check_resumable(tmp_path, {**settings, "planner_overrides": overrides}, {"c2/cube": [faithful]}) is None
    assert "planner overrides" in check_resumable(tmp_path, settings, {"c2/cube": [faithful]})


def test_a_folder_made_with_overrides_is_not_resumed_without_them(tmp_path):
    """The settings check compares the controller and planner overrides both ways: a folder
    made with ``--set`` / ``--planner-set`` is not resumed by a run without them, nor the reverse."""
    import json

    from rg_lab.eval.planning import check_resumable

    settings = {"pairs": 5, "repeats": 5, "steps_per_waypoint": 600, "seed": 0, "quick": False,
                "plan_timeout_s": 30.0, "balanced_scores": False, "on_waypoint_failure": "next"}
    for key, value in (("controller_overrides", {"contact_loss_steps": 5}), ("planner_overrides", {"restarts": 3})):
        (tmp_path / "settings.json").write_text(json.dumps({**settings, key: value}))
        assert key in check_resumable(tmp_path, settings, {})
        assert check_resumable(tmp_path, {**settings, key: value}, {}) is None
        (tmp_path / "settings.json").write_text(json.dumps(settings))
        assert key in check_resumable(tmp_path, {**settings, key: value}, {})


@pytest.mark.parametrize("folder", ["ablation", "ablation_plan_per_repeat"])
def test_the_recorded_command_parses_and_reproduces_the_settings(folder):
    """settings.json's command is one a user can rerun: rg eval's own parser takes it (the
    physics is recorded, not an option: it was once written as '--physics {...}'), and the
    options it gives are the recorded settings."""
    import argparse
    import shlex
    from pathlib import Path

    from rg_lab.eval.evaluate import add_arguments, recorded_command

    settings = json.loads((Path(__file__).resolve().parents[2] / "results" / folder / "settings.json").read_text())
    settings.pop("command")
    command = recorded_command(settings)
    assert command.startswith("rg eval ") and "--physics" not in command
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(shlex.split(command)[2:])
    for k in ("objects", "conditions", "pairs", "repeats", "steps_per_waypoint", "plan_timeout_s", "seed",
              "on_waypoint_failure", "max_replans", "replan_outside_mm"):
        assert getattr(args, k) == settings[k], k
    assert args.plan_per_repeat == settings.get("plan_per_repeat", False)
    assert not args.nominal and args.final_approach
