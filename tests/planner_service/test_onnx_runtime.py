"""``--runtime onnx`` in the service: the shipped models on ONNX Runtime plan exactly what they
plan on torch (same seed, same request -> same path), and the flag reaches the registry."""

from __future__ import annotations

import argparse

import msgpack
import numpy as np
import pytest
from rg_common import codec
from rg_common.messages import PlanRequest
from rg_planner.app import add_args, provider_from_args
from rg_planner.core import PlannerConfig
from rg_planner.learn.onnx_scorer import OnnxScorer
from rg_planner.scoring import ScorerProvider

from tests.planner_service._support import IDENTITY, QUARTER_TURN_Z
from tests.planner_service.test_scoring_and_handler import make_app

QUERY = {"object": "cube", "start": IDENTITY, "goal": QUARTER_TURN_Z, "seed": 3, "max_iterations": 300,
         "timeout_s": 60.0}
"""The 90 degree cube query (the benchmark's), with a budget large enough never to time out."""


def plan_with(runtime: str, per_object: bool):
    prov = ScorerProvider.learned("unified", per_object=per_object, runtime=runtime)
    app, _ = make_app(prov, planner=PlannerConfig(restarts=3))
    return app.handle(codec.decode(PlanRequest, msgpack.packb(QUERY)))


@pytest.mark.slow
@pytest.mark.parametrize("per_object", [False, True], ids=["unified", "cube-model"])
def test_same_path_with_both_runtimes(per_object):
    a, b = plan_with("torch", per_object), plan_with("onnx", per_object)
    assert a.found and b.found and not a.timed_out and not b.timed_out
    assert a.scorer == b.scorer == ("learned:cube" if per_object else "learned:unified")
    assert (a.iterations, a.nodes) == (b.iterations, b.nodes)
    assert len(a.waypoints) == len(b.waypoints) >= 2
    for wa, wb in zip(a.waypoints, b.waypoints):
        assert np.array_equal(np.r_[wa.pos_m, wa.quat_wxyz], np.r_[wb.pos_m, wb.quat_wxyz])
    assert np.max(np.abs(np.subtract(a.scores, b.scores))) <= 1e-5
    assert np.max(np.abs(np.subtract(a.robust_scores, b.robust_scores))) <= 1e-5


def test_runtime_flag_reaches_the_registry():
    p = argparse.ArgumentParser()
    add_args(p)
    args = p.parse_args(["--runtime", "onnx", "--inference-threads", "2"])
    prov = provider_from_args(args)
    inner = prov.models["unified"].inner
    assert isinstance(inner, OnnxScorer) and inner.session.get_session_options().intra_op_num_threads == 2
    with pytest.raises(SystemExit):
        p.parse_args(["--runtime", "tensorflow"])
