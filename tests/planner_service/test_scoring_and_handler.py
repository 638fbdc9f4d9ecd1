"""Scorer provider (sources, clouds, checks), trace capping and the request handler, without Zenoh."""

from __future__ import annotations

import math
import sys
import threading
import time
import types

import msgpack
import numpy as np
import pytest
from rg_common import codec, keys
from rg_common.errors import MessageError
from rg_common.messages import RollerState, PlanRequest
from rg_common.objects import OBJECT_NAMES, OBJECTS
from rg_planner.app import (
    PlannerApp,
    ServiceConfig,
    add_args,
    capped_tree,
    provider_from_args,
    service_config_from_args,
)
from rg_planner.core import PlannerConfig, ThresholdScorer, TreeTrace
from rg_planner.scoring import (
    CLOUD_CENTRE_TOLERANCE_M,
    DEFAULT_POINTS,
    ProviderError,
    ScorerProvider,
    box_cloud,
    check_cloud,
    resample,
)

from tests.planner_service._support import HALF_TURN_X, HAND, IDENTITY, StubNode, cube_request, ellipsoid_cloud


def decode(m: dict) -> PlanRequest:
    return codec.decode(PlanRequest, msgpack.packb(m))


# ------------------------------------------------------------------ clouds
def test_box_cloud_lies_on_the_box_surface():
    size = np.array(OBJECTS["rectangular"].size_m)
    p = box_cloud(size, 2000, seed=1)
    assert p.shape == (2000, 3)
    on_face = np.isclose(np.abs(p), size / 2).any(axis=1)
    assert on_face.all() and (np.abs(p) <= size / 2 + 1e-12).all()
    np.testing.assert_array_equal(p, box_cloud(size, 2000, seed=1))


@pytest.mark.parametrize("m,n", [(64, 1024), (1024, 1024), (20000, 1024), (100, 7)])
def test_resample_gives_n_points_of_the_cloud_seeded(m, n):
    pts = np.random.default_rng(0).normal(size=(m, 3)) * 0.01
    out = resample(pts, n, seed=4)
    assert out.shape == (n, 3)
    rows = {tuple(r) for r in pts}
    assert all(tuple(r) in rows for r in out)
    if m >= n:
        assert len({tuple(r) for r in out}) == n, "no repeats when there are enough points"
    else:
        assert len({tuple(r) for r in out}) == m, "every point used before any repeats"
    np.testing.assert_array_equal(out, resample(pts, n, seed=4))
    assert not np.array_equal(out, resample(pts, n, seed=5))


def test_cloud_checks():
    cloud = np.array(ellipsoid_cloud(500))
    check_cloud(cloud)
    check_cloud(cloud + [CLOUD_CENTRE_TOLERANCE_M * 0.9, 0, 0])
    with pytest.raises(MessageError) as e:
        check_cloud(cloud + [0, 0, 0.2])
    assert e.value.code == "off_centre"
    for bad in (np.full((100, 3), 0.001), cloud * 10):
        with pytest.raises(MessageError) as e:
            check_cloud(bad)
        assert e.value.code == "bad_cloud"


# ------------------------------------------------------------------ providers
def test_synthetic_provider_uses_the_shared_geometry_clouds_for_known_objects():
    prov = ScorerProvider.synthetic()
    assert prov.source == "synthetic" and prov.cloud_source == "geometry"
    for name in OBJECT_NAMES:
        s = prov.for_object(name)
        assert isinstance(s.scorer, ThresholdScorer) and s.model == "synthetic"
        assert s.cloud.shape == (DEFAULT_POINTS, 3)
        size = np.ptp(s.cloud, axis=0)
        np.testing.assert_allclose(size, OBJECTS[name].size_m, atol=0.006)  # the facts sheet's sizes
        assert prov.for_object(name).cloud is s.cloud, "cached"
    with pytest.raises(MessageError):
        prov.for_object("teapot")


def test_injected_cloud_source():
    calls = []

    def mine(name, n, seed):
        calls.append((name, n, seed))
        return box_cloud(OBJECTS[name].size_m, n, seed)

    prov = ScorerProvider.synthetic(n_points=256, cloud_for_object=mine)
    assert prov.for_object("mug").cloud.shape == (256, 3)
    prov.for_object("mug")
    assert calls == [("mug", 256, 0)]


class FakeLearned:
    """A stand-in for the registry's LearnedScorer: records the clouds it is given."""

    def __init__(self, name: str, n_points: int):
        self.name = name
        self.n_points = n_points
        self.clouds: list[tuple[int, ...]] = []
        self.inner = ThresholdScorer()

    def score(self, cloud, starts, goals):
        self.clouds.append(np.asarray(cloud).shape)
        return self.inner.score(cloud, starts, goals)


def fake_registry(available: list[str], n_points: int = 512, fail: str | None = None):
    loaded: dict[str, FakeLearned] = {}

    def load_scorer(name, **kw):
        if name == fail:
            raise OSError("checkpoint truncated")
        loaded[name] = FakeLearned(name, n_points)
        loaded[name].load_kwargs = kw
        return loaded[name]

    reg = types.SimpleNamespace(available_models=lambda: list(available), load_scorer=load_scorer, loaded=loaded)
    return reg


def test_learned_unified_model_serves_everything():
    reg = fake_registry(["unified", "cube"])
    prov = ScorerProvider.learned(registry=reg)
    assert list(prov.models) == ["unified"]
    s = prov.for_object("cube")
    assert s.model == "learned:unified" and s.cloud.shape == (512, 3)
    p = prov.for_points(np.array(ellipsoid_cloud(3000)), seed=1)
    assert p.model == "learned:unified" and p.cloud.shape == (512, 3)


def test_balanced_scores_load_the_models_without_prior_correction():
    reg = fake_registry(["unified"])
    ScorerProvider.learned(registry=reg)
    assert reg.loaded["unified"].load_kwargs == {}
    ScorerProvider.learned(registry=reg, balanced_scores=True)
    assert reg.loaded["unified"].load_kwargs == {"use_prior": False}


def test_learned_per_object_models():
    reg = fake_registry(["unified", "cube", "mug"])
    prov = ScorerProvider.learned(per_object=True, registry=reg)
    assert prov.for_object("cube").model == "learned:cube"
    assert prov.for_object("mug").model == "learned:mug"
    assert prov.for_object("prism_w_handle").model == "learned:unified", "no own model: the unified one"
    assert prov.for_points(np.array(ellipsoid_cloud(100)), 0).model == "learned:unified"
    only_own = ScorerProvider.learned(per_object=True, registry=fake_registry(["cube"]))
    assert only_own.for_object("cube").model == "learned:cube"
    with pytest.raises(MessageError) as e:
        only_own.for_object("mug")
    assert e.value.code == "no_model"
    with pytest.raises(MessageError) as e:
        only_own.for_points(np.array(ellipsoid_cloud(100)), 0)
    assert e.value.code == "no_model"


@pytest.mark.parametrize("available,kw,fail", [
    ([], {}, None),
    (["cube"], {}, None),
    (["unified"], {"model": "big"}, None),
    (["unified"], {}, "unified"),
])
def test_learned_missing_or_broken_model_says_use_synthetic(available, kw, fail):
    with pytest.raises(ProviderError) as e:
        ScorerProvider.learned(registry=fake_registry(available, fail=fail), **kw)
    assert "--scorer synthetic" in str(e.value)


def test_learned_without_registry_module_says_use_synthetic(monkeypatch):
    monkeypatch.setitem(sys.modules, "rg_planner.learn.registry", None)
    with pytest.raises(ProviderError) as e:
        ScorerProvider.learned()
    assert "--scorer synthetic" in str(e.value) and "rg_planner.learn.registry" in str(e.value)


def test_args_map_onto_the_configs():
    import argparse

    p = argparse.ArgumentParser()
    add_args(p)
    args = p.parse_args(["--scorer", "synthetic", "--workers", "3", "--restarts", "2", "--no-robust",
                         "--synthetic-max-rot-deg", "20", "--threshold", "0.5"])
    cfg = service_config_from_args(args)
    assert cfg.workers == 3 and cfg.planner.restarts == 2 and cfg.planner.robust_copies == 0
    assert cfg.planner.threshold == 0.5
    prov = provider_from_args(args)
    assert prov.models["synthetic"].max_rot_rad == pytest.approx(math.radians(20))
    assert service_config_from_args(p.parse_args([])).planner == PlannerConfig()
    default = service_config_from_args(p.parse_args([]))
    assert default.feasible_candidates and default.planner.batch_directions
    off = service_config_from_args(p.parse_args(["--no-feasible-candidates", "--no-batch-directions"]))
    assert not off.feasible_candidates and not off.planner.batch_directions
    alg1 = service_config_from_args(p.parse_args(["--cut-at-first-failure", "--midpoints", "0", "--no-direct-first"]))
    assert alg1.planner.cut_at_first_failure and alg1.planner.midpoint_candidates == 0
    assert not alg1.planner.direct_connect_first and not default.planner.cut_at_first_failure
    assert p.parse_args(["--torch-threads", "2"]).torch_threads == 2 and p.parse_args([]).torch_threads == 1
    for bad in (["--workers", "0"], ["--restarts", "0"], ["--max-timeout-s", "-1"], ["--trace-max-nodes", "3"],
                ["--midpoints", "-1"]):
        with pytest.raises(ValueError):
            service_config_from_args(p.parse_args(bad))


# ------------------------------------------------------------------ trace capping
def random_trace(n: int, seed: int, path_len: int = 6) -> TreeTrace:
    rng = np.random.default_rng(seed)
    parents = np.array([-1] + [int(rng.integers(0, i)) for i in range(1, n)])
    # a path: the last node and its ancestors; make the last node deep by chaining it
    for i in range(n - path_len, n):
        parents[i] = i - 1
    chain = [n - 1]
    while parents[chain[-1]] != -1:
        chain.append(int(parents[chain[-1]]))
    poses = np.hstack([rng.uniform(-0.02, 0.02, (n, 3)), np.tile([1.0, 0, 0, 0], (n, 1))])
    depths = np.zeros(n, dtype=int)
    return TreeTrace(poses, parents, np.ones(n), np.zeros(n, dtype=int), depths, tuple(chain[::-1]))


@pytest.mark.parametrize("n,cap", [(50, 100), (5000, 4000), (10000, 16), (300, 299)])
def test_capped_tree_keeps_a_tree_and_the_path(n, cap):
    tr = random_trace(n, seed=n)
    pos, parents = capped_tree(tr, cap)
    assert len(pos) == len(parents) == min(n, cap)
    assert parents[0] == -1 and (parents[1:] >= 0).all() and (parents[1:] < np.arange(1, len(parents))).all()
    # following parents from the last kept node gives the path's positions
    chain = [len(parents) - 1]
    while parents[chain[-1]] != -1:
        chain.append(int(parents[chain[-1]]))
    np.testing.assert_array_equal(pos[chain[::-1]], tr.positions_m[list(tr.path_indices)])


def test_capped_tree_without_a_path_keeps_the_oldest_nodes():
    tr = random_trace(500, seed=3)
    tr = TreeTrace(tr.poses, tr.parents, tr.edge_scores, tr.iterations_added, tr.depths, ())
    pos, parents = capped_tree(tr, 40)
    np.testing.assert_array_equal(parents, tr.parents[:40])
    np.testing.assert_array_equal(pos, tr.positions_m[:40])


def test_events_are_capped():
    app, node = make_app(trace_max_nodes=16)
    for req in (cube_request(seed=2), {"object": "cube", "start": IDENTITY, "goal": HALF_TURN_X, "max_iterations": 30}):
        app.handle(decode(req))
    for ev in node.publishers[keys.event_plan(HAND)].sent:
        parents = np.array(ev.tree_parent)
        assert 2 <= len(parents) <= 16 and len(ev.tree_pos_m) == len(parents)
        assert parents[0] == -1 and (parents[1:] < np.arange(1, len(parents))).all() and (parents[1:] >= 0).all()


# ------------------------------------------------------------------ the handler, directly
def make_app(provider=None, **cfg) -> tuple[PlannerApp, StubNode]:
    node = StubNode()
    app = PlannerApp(node, provider or ScorerProvider.synthetic(), ServiceConfig(**cfg))
    return app, node


def test_app_declares_its_keys_and_warns_about_synthetic():
    _, node = make_app(workers=3)
    assert node.served[keys.srv_plan(HAND)][0] is PlanRequest and node.served[keys.srv_plan(HAND)][2] == 3
    assert keys.event_plan(HAND) in node.publishers
    assert node.subscribed == [(keys.state_rollers(HAND), RollerState)]  # the hand's clock for the events' stamps
    assert any(level == "warning" and "SYNTHETIC" in text for level, text in node.logged)


def test_request_budgets_reach_the_core_and_events_are_sent():
    app, node = make_app(planner=PlannerConfig(restarts=3, robust_copies=0))
    reply = app.handle(decode({"object": "cube", "start": IDENTITY, "goal": HALF_TURN_X, "max_iterations": 2, "seed": 9}))
    assert not reply.found and reply.iterations == 3 * 2 and reply.restarts == 3
    reply2 = app.handle(decode(cube_request(seed=9)))
    assert reply2.found and reply2.robust_scores == () and reply2.scorer == "synthetic"
    sent = node.publishers[keys.event_plan(HAND)].sent
    assert [e.found for e in sent] == [False, True]
    assert app.answered == 2 and app.found == 1


def test_known_objects_plan_among_feasible_candidates_clouds_do_not(monkeypatch):
    """The handler hands the core the object's feasibility test (a request cloud has no shape)."""
    import rg_planner.app as app_module
    from rg_planner.core.feasible import GraspFeasibility

    seen = []
    real_plan = app_module.plan

    def spy(*a, **kw):
        seen.append(kw.get("feasible"))
        return real_plan(*a, **kw)

    monkeypatch.setattr(app_module, "plan", spy)
    app, _ = make_app(planner=PlannerConfig(restarts=1, robust_copies=0))
    app.handle(decode(cube_request(seed=1)))
    assert isinstance(seen[-1], GraspFeasibility)
    app_off, _ = make_app(planner=PlannerConfig(restarts=1, robust_copies=0), feasible_candidates=False)
    app_off.handle(decode(cube_request(seed=1)))
    assert seen[-1] is None


def test_robust_scores_reported_when_robustness_is_on():
    app, _ = make_app()
    reply = app.handle(decode(cube_request(seed=1)))
    assert reply.found and len(reply.robust_scores) == len(reply.scores)
    assert all(r <= s for r, s in zip(reply.robust_scores, reply.scores))


def test_learned_scorer_gets_its_point_count():
    reg = fake_registry(["unified"], n_points=300)
    prov = ScorerProvider.learned(registry=reg)
    app, _ = make_app(prov, planner=PlannerConfig(restarts=1, robust_copies=0))
    reply = app.handle(decode({"points": ellipsoid_cloud(5000), "start": IDENTITY, "goal": cube_request()["goal"]}))
    assert reply.found and reply.scorer == "learned:unified"
    assert set(reg.loaded["unified"].clouds) == {(300, 3)}


def test_time_budget_runs_out():
    strict = ScorerProvider.synthetic(max_rot_rad=math.radians(1.0), max_pos_m=1e-4)
    app, _ = make_app(strict)
    t0 = time.monotonic()
    reply = app.handle(decode({"object": "cube", "start": IDENTITY, "goal": HALF_TURN_X,
                               "max_iterations": 100000, "timeout_s": 0.05}))
    assert not reply.found and reply.timed_out and time.monotonic() - t0 < 5.0


def test_stopping_cancels_a_long_search():
    strict = ScorerProvider.synthetic(max_rot_rad=math.radians(1.0), max_pos_m=1e-4)
    app, node = make_app(strict)
    req = decode({"object": "cube", "start": IDENTITY, "goal": HALF_TURN_X, "max_iterations": 100000, "timeout_s": 50.0})
    timer = threading.Timer(0.2, lambda: setattr(node, "stopping", True))
    timer.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(MessageError) as e:
            app.handle(req)
    finally:
        timer.cancel()
    assert e.value.code == "unavailable" and time.monotonic() - t0 < 5.0
    with pytest.raises(MessageError):
        app.handle(decode(cube_request()))
