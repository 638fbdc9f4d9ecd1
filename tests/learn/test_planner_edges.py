"""Pairs from the planner's own edge distribution (issue 20 item 1) and their datagen path; the
datagen stall (a worker that dies must fail the run, not restart forever)."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rg_common.contact_geometry import object_shape
from rg_common.quat import POS, QUAT, quat_angle_many
from rg_lab.data.datagen import DatagenConfig, draw_pairs, generate, main, parse_shares
from rg_lab.data.dataset import read_dataset
from rg_lab.data.planner_edges import (
    KIND_GOAL,
    KIND_ROTATION,
    KIND_SELECTED,
    KIND_TRANSLATION,
    KIND_UNIFORM,
    KIND_WEIGHTED,
    KINDS,
    PlannerEdgeConfig,
    grasp_feasible_for,
    kind_counts,
    sample_planner_edges,
)
from rg_lab.data.sampling import within_tolerance
from rg_planner.core.feasible import GraspFeasibility

from .test_datagen import PHYSICS, FakeRunner

STEP_POS, STEP_ROT = 0.006, math.radians(11.0)


def _fast_feasible(name="cube"):
    """The batched equivalent of grasp_feasibility (tests/planner/test_feasible.py), for speed."""
    f = GraspFeasibility(object_shape(name))
    return lambda row: bool(f(np.asarray(row)[None])[0])


def test_kind_counts_follow_the_shares_and_sum_to_n():
    cfg = PlannerEdgeConfig()
    for n in (0, 1, 7, 100, 257):
        c = kind_counts(n, cfg)
        assert sum(c.values()) == n
        for k, share in cfg.shares().items():
            assert abs(c[k] - n * share) < 1.0
    assert kind_counts(10, PlannerEdgeConfig(rotation=1.0, translation=0, weighted=0, goal=0, uniform=0)) == {
        KIND_ROTATION: 10, KIND_TRANSLATION: 0, KIND_WEIGHTED: 0, KIND_GOAL: 0, KIND_UNIFORM: 0, KIND_SELECTED: 0}


def test_bad_shares_are_refused():
    with pytest.raises(ValueError):
        PlannerEdgeConfig(rotation=0.5)  # sums to 1.2
    with pytest.raises(ValueError):
        PlannerEdgeConfig(rotation=-0.1, translation=0.5)
    with pytest.raises(ValueError):
        PlannerEdgeConfig(step_pos_m=0.0)
    with pytest.raises(ValueError):
        kind_counts(-1, PlannerEdgeConfig())
    assert parse_shares("rotation=0.5,goal=0.5") == {**{k: 0.0 for k in KINDS}, "rotation": 0.5, "goal": 0.5}
    for bad in ("rotation", "spin=1", "rotation=x"):
        with pytest.raises(ValueError):
            parse_shares(bad)


@pytest.mark.slow
def test_edges_are_planner_steps_from_feasible_poses():
    feasible = _fast_feasible()
    n = 120
    s, g, kinds = sample_planner_edges(np.random.default_rng(0), n, feasible)
    counts = kind_counts(n, PlannerEdgeConfig())
    assert {k: int((kinds == k).sum()) for k in KINDS} == counts
    assert not within_tolerance(s, g).any()
    d = np.linalg.norm(g[:, POS] - s[:, POS], axis=1)
    a = quat_angle_many(s[:, QUAT], g[:, QUAT])
    planner = kinds != KIND_UNIFORM
    assert all(feasible(p) for p in s[planner])  # tree poses are feasible
    assert all(feasible(p) for p in g[kinds == KIND_GOAL])  # and so are goals
    steps = (kinds == KIND_ROTATION) | (kinds == KIND_TRANSLATION) | (kinds == KIND_WEIGHTED)
    assert all(feasible(p) for p in g[steps])  # and step ends (the planner stops before an ungraspable step)
    rot, tra, wei = kinds == KIND_ROTATION, kinds == KIND_TRANSLATION, kinds == KIND_WEIGHTED
    assert np.all(d[rot] < 1e-12) and np.all(a[rot] <= math.radians(120) + 1e-9)
    assert np.all(a[tra] < 1e-6) and np.all(d[tra] <= 0.070 + 1e-12)
    assert np.all((d[wei] > 0) & (a[wei] > 0)) and np.all(d[wei] <= 0.070 + 1e-12) and np.all(a[wei] <= math.radians(120) + 1e-9)
    # steps are multiples of the step size (all but the last step of a direction, which lands on
    # the candidate): most rotation angles are k * 11 deg, most translations k * 6 mm, k >= 1
    k_rot, k_tra = a[rot] / STEP_ROT, d[tra] / STEP_POS
    assert np.mean(np.abs(k_rot - np.round(k_rot)) < 1e-6) > 0.5 and np.all(np.round(k_rot) <= 11)
    assert np.mean(np.abs(k_tra - np.round(k_tra)) < 1e-6) > 0.5
    assert len(np.unique(np.round(k_rot[np.abs(k_rot - np.round(k_rot)) < 1e-6]))) >= 4  # several multiples
    # short edges, unlike uniform pairs: the median planner step is far below the uniform pairs'
    assert np.median(a[rot]) < np.median(a[kinds == KIND_UNIFORM])
    # goal connections span large rotations
    assert a[kinds == KIND_GOAL].max() > math.radians(90)
    # seeded
    s2, g2, k2 = sample_planner_edges(np.random.default_rng(0), n, feasible)
    np.testing.assert_array_equal(s, s2)
    np.testing.assert_array_equal(g, g2)
    assert list(k2) == list(kinds)


def test_grasp_feasible_for_is_grasp_feasibility():
    """The datagen's default feasibility test is rg_common's grasp_feasibility itself."""
    rng = np.random.default_rng(3)
    fast, slow = _fast_feasible("mug"), grasp_feasible_for("mug")
    from rg_common.quat import random_quat_many
    rows = np.hstack([rng.uniform(-0.02, 0.02, (12, 3)), random_quat_many(rng, 12)])
    assert [fast(r) for r in rows] == [slow(r) for r in rows]
    with pytest.raises(KeyError):
        grasp_feasible_for("teapot")


@pytest.mark.slow
def test_planner_distribution_datagen_tiny_run(tmp_path):
    """A tiny planner-edge run (fake sim): shards record the distribution and each row's kind,
    rebalancing and resuming work as for uniform pairs."""
    cfg = DatagenConfig("cube", 2, pairs_per_shard=12, rebalance=1, seed=4, processes=1, distribution="planner")
    runner = FakeRunner()
    counts = generate(cfg, tmp_path, runner=runner, progress=False, log=lambda s: None, physics=PHYSICS,
                      ctl_version="fake", feasible=_fast_feasible())
    assert counts["sampled_shards"] == 2 and counts["rebalanced_shards"] == 2
    ds = read_dataset(tmp_path)
    sampled = [m for m in ds.metas if m.sampling["source"] == "sampled"]
    for m in sampled:
        assert m.sampling["distribution"] == "planner" and m.sampling["planner_edges"]["rotation"] == 0.3
        assert sum(m.sampling["kind_counts"].values()) == len(m.sampling["kinds"])
        assert set(m.sampling["kinds"]) <= set(KINDS)
    # the pairs are the sampler's for the shard's generator
    s, g, kinds = draw_pairs(cfg, 0, _fast_feasible())
    np.testing.assert_array_equal(runner.calls[0][1], len(s))
    again = generate(cfg, tmp_path, runner=FakeRunner(), progress=False, log=lambda s: None, physics=PHYSICS,
                     ctl_version="fake", feasible=_fast_feasible())
    assert again["skipped_shards"] == 2 and again["episodes"] == 0
    with pytest.raises(ValueError):
        DatagenConfig("cube", 1, distribution="gaussian")


def test_cli_sampling_options_are_checked(tmp_path):
    for bad in (["--max-rel-rot-deg", "0"], ["--max-rel-rot-deg", "200"], ["--edge-shares", "rotation=1"],
                ["--distribution", "planner", "--edge-shares", "rotation=0.9"]):
        with pytest.raises(SystemExit):
            main(["--object", "cube", "--out", str(tmp_path), "--shards", "1", *bad])
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.slow
def test_cli_planner_distribution_with_a_process_pool(tmp_path):
    """`rg lab datagen --distribution planner --max-rel-rot-deg 60` with 2 worker processes on the
    real sim: a non-default sampling config through the command line, no script needed."""
    args = ["--object", "cube", "--out", str(tmp_path), "--shards", "1", "--pairs-per-shard", "4", "--rebalance", "0",
            "--steps", "20", "--processes", "2", "--distribution", "planner", "--max-rel-rot-deg", "60", "--quiet"]
    run = subprocess.run([sys.executable, "-m", "rg_lab.data.datagen", *args], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-2000:]
    ds = read_dataset(tmp_path)
    m = ds.metas[0]
    assert m.sampling["distribution"] == "planner" and math.isclose(m.sampling["max_rel_rot_rad"], math.radians(60))
    assert len(ds) + m.extra["grasp_failures"] + m.extra["unhealthy"] == 4


@pytest.mark.slow
def test_a_dying_worker_fails_the_run_instead_of_stalling(tmp_path):
    """The datagen stall of issue 20: a script that starts datagen with a process pool but has no
    `if __name__ == "__main__":` guard. Every spawned worker re-runs the script and dies while
    starting; multiprocessing.Pool restarted them forever and no shard ever came. Now the run
    fails within seconds and says why."""
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent(f"""
        import math
        from rg_lab.data.datagen import DatagenConfig, generate
        from rg_lab.data.sampling import PairSamplingConfig
        cfg = DatagenConfig("cube", shards=1, pairs_per_shard=4, rebalance=0, steps=20, processes=2,
                            sampling=PairSamplingConfig(max_rel_rot_rad=math.radians(60)))
        generate(cfg, {str(tmp_path / "out")!r}, progress=False)
    """))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=180)
    assert run.returncode != 0
    assert "__main__" in run.stderr and "worker process" in run.stderr


def test_step_edges_end_where_the_planner_would_stop():
    """The planner's expansions stop at their first ungraspable step, so the step edges
    labelled end before it; without the rule (the old sampler) some end at poses the hand
    cannot hold (the mug: many such poses)."""
    feasible = _fast_feasible("mug")
    only_steps = dict(rotation=0.4, translation=0.2, weighted=0.4, goal=0.0, uniform=0.0)
    _, g, _ = sample_planner_edges(np.random.default_rng(3), 40, feasible, PlannerEdgeConfig(**only_steps))
    assert all(feasible(p) for p in g)
    _, g_old, _ = sample_planner_edges(np.random.default_rng(3), 40, feasible,
                                       PlannerEdgeConfig(**only_steps, feasible_step_ends=False))
    assert not all(feasible(p) for p in g_old)
