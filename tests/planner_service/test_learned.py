"""The learned source against the real registry (``rg_planner.learn.registry``) with an untrained
network of the shipped architecture: the API the service relies on, and the default
``--scorer learned`` path end to end. Scores of an untrained net mean nothing; only the plumbing
is checked."""

from __future__ import annotations

import os

import msgpack
import numpy as np
import pytest
import torch
from rg_common import codec, keys
from rg_common.messages import PlanRequest
from rg_planner.core import PlannerConfig
from rg_planner.scoring import KNOWN_CLOUD_POINTS, OVERSAMPLE, ScorerProvider, SerializedScorer

from tests.planner_service._support import IDENTITY, QUARTER_TURN_Z, ask, ellipsoid_cloud, wait_serving
from tests.planner_service.test_scoring_and_handler import make_app
from tests.zenoh_helpers import client, python_module, router, spawn, stop

HAND = "learned-test"


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    from rg_planner.learn.model import ReachabilityNet, save_model

    d = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    save_model(d / "unified.pt", ReachabilityNet())
    return d


@pytest.fixture
def env_models(models_dir, monkeypatch):
    from rg_planner.learn import registry

    monkeypatch.setenv(registry.ENV_MODELS, str(models_dir))
    return models_dir


@pytest.mark.slow
def test_registry_scorer_through_the_handler(env_models):
    prov = ScorerProvider.learned()
    model = prov.models["unified"]
    assert isinstance(model, SerializedScorer) and prov.n_points("unified") == model.inner.n_points
    known = prov.for_object("cube")
    assert known.model == "learned:unified" and known.cloud.shape == (KNOWN_CLOUD_POINTS, 3)
    cloud = prov.for_points(np.array(ellipsoid_cloud(20000)), seed=0)
    assert cloud.cloud.shape == (OVERSAMPLE * model.inner.n_points, 3)
    app, _ = make_app(prov, planner=PlannerConfig(restarts=1, robust_copies=0))
    for req in ({"object": "mug", "start": IDENTITY, "goal": QUARTER_TURN_Z, "max_iterations": 5},
                {"points": ellipsoid_cloud(500), "start": IDENTITY, "goal": QUARTER_TURN_Z, "max_iterations": 5}):
        reply = app.handle(codec.decode(PlanRequest, msgpack.packb(req)))
        assert reply.scorer == "learned:unified" and reply.iterations >= 1
        assert all(0.0 <= s <= 1.0 for s in reply.scores)


@pytest.mark.slow
def test_learned_service_starts_and_answers(models_dir):
    from rg_planner.learn import registry

    env = dict(os.environ, **{registry.ENV_MODELS: str(models_dir)})
    with router() as ep, client(ep) as s:
        proc = spawn(python_module("rg_planner", "--hand", HAND, "--connect", ep, "--restarts", "1", "--no-robust"), env=env)
        try:
            wait_serving(s, 120.0, key=keys.srv_plan(HAND))
            a = ask(s, {"object": "cube", "start": IDENTITY, "goal": QUARTER_TURN_Z, "max_iterations": 5},
                    key=keys.srv_plan(HAND), timeout_s=60.0)
            assert a.ok and a.data["scorer"] == "learned:unified", a.data
        finally:
            rc = stop(proc, timeout_s=10.0)
            out = proc.stdout.read() if proc.stdout else ""
        assert rc == 0, out
        assert "SYNTHETIC" not in out
