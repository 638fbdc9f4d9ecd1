"""``OnnxScorer`` (``rg_planner.learn.onnx_scorer``) against ``LearnedScorer`` on every shipped
model: same scores (1e-5, prior correction and temperature included), same input checks, and
no torch anywhere in its import chain."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rg_common.object_geometry import sample_surface
from rg_planner.learn import registry
from rg_planner.learn.onnx_scorer import OnnxScorer

TOL = 1e-5
SHIPPED = registry.available_models(registry.RUNTIME_TORCH)


def random_pairs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random starts; goals random for half the pairs (mostly unreachable) and a small random
    motion of the start for the other half (many reachable), so the scores spread over [0, 1]."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    starts = np.concatenate([rng.uniform(-0.003, 0.003, size=(n, 3)), q], axis=1)
    near = rng.random(n) < 0.5
    qg = np.where(near[:, None], q + rng.normal(scale=0.08, size=(n, 4)), rng.normal(size=(n, 4)))
    qg /= np.linalg.norm(qg, axis=1, keepdims=True)
    xg = np.where(near[:, None], starts[:, :3] + rng.uniform(-0.002, 0.002, size=(n, 3)),
                  rng.uniform(-0.02, 0.02, size=(n, 3)))
    return starts, np.concatenate([xg, qg], axis=1)


@pytest.fixture(scope="module", params=SHIPPED)
def pair(request):
    name = request.param
    return (name, registry.load_scorer(name, runtime="torch", batch_size=64),
            registry.load_scorer(name, runtime="onnx", batch_size=64))


def test_every_shipped_model_has_its_onnx_export():
    assert SHIPPED, "no shipped models"
    assert registry.available_models(registry.RUNTIME_ONNX) == SHIPPED


def test_onnx_scores_equal_torch_scores(pair):
    name, torch_scorer, onnx_scorer = pair
    assert onnx_scorer.n_points == torch_scorer.n_points and onnx_scorer.name == name
    assert onnx_scorer.prior == torch_scorer.prior and onnx_scorer.prior is not None
    s, g = random_pairs(300, 7)  # 300 > batch_size: several chunks
    cloud = sample_surface("mug", 700, 3)  # an array cloud (resampled by the scorers)
    spread = []
    for kind, args, kw in (("named cloud", ("cube", s, g), {}),
                           ("array cloud, no object", (cloud, s, g), {}),
                           ("array cloud as mug", (cloud, s, g), {"prior_object": "mug"})):
        a, b = torch_scorer.score(*args, **kw), onnx_scorer.score(*args, **kw)
        assert a.shape == b.shape == (300,) and b.dtype == np.float64
        assert np.max(np.abs(a - b)) <= TOL, (name, kind, float(np.max(np.abs(a - b))))
        spread.append(b.max() - b.min())
    assert max(spread) > 0.3, f"scores all alike would test little: {spread}"


def test_prior_and_temperature_are_applied(pair):
    """Without the correction both runtimes agree too, and the correction moves the scores."""
    name, _, onnx_scorer = pair
    raw_t = registry.load_scorer(name, runtime="torch", use_prior=False)
    raw_o = registry.load_scorer(name, runtime="onnx", use_prior=False)
    s, g = random_pairs(100, 11)
    a, b = raw_t.score("cube", s, g), raw_o.score("cube", s, g)
    assert np.max(np.abs(a - b)) <= TOL
    assert onnx_scorer.prior.temperature != 1.0
    expected = onnx_scorer.prior.apply(b, onnx_scorer.prior.offset("cube"))
    assert np.max(np.abs(onnx_scorer.score("cube", s, g) - expected)) <= 1e-12
    assert np.max(np.abs(onnx_scorer.score("cube", s, g) - b)) > 1e-3


@pytest.mark.parametrize("runtime", registry.RUNTIMES)
def test_bad_input_is_refused_the_same_way(runtime):
    sc = registry.load_scorer("cube", runtime=runtime)
    s, g = random_pairs(3, 0)
    bad = [((s[:, :6], g[:, :6]), "must both be"), ((s, g[:2]), "must both be"), ((s[0], g[0]), "must both be")]
    nan = s.copy()
    nan[1, 2] = np.nan
    bad.append(((nan, g), "finite"))
    for (a, b), msg in bad:
        with pytest.raises(ValueError, match=msg):
            sc.score("cube", a, b)
    with pytest.raises(ValueError, match="point cloud"):
        sc.score(np.zeros((0, 3)), s, g)
    with pytest.raises(ValueError, match="non-finite"):
        sc.score(np.full((10, 3), np.nan), s, g)
    assert sc.score("cube", np.zeros((0, 7)), np.zeros((0, 7))).shape == (0,)
    with pytest.raises(ValueError, match="batch_size"):
        registry.load_scorer("cube", runtime=runtime, batch_size=0)


def test_registry_runtime_errors():
    with pytest.raises(ValueError, match="unknown runtime"):
        registry.load_scorer("cube", runtime="tensorflow")
    with pytest.raises(ValueError, match="CPU only"):
        registry.load_scorer("cube", runtime="onnx", device="cuda")
    with pytest.raises(ValueError, match="threads"):
        registry.load_scorer("cube", runtime="onnx", threads=0)
    with pytest.raises(KeyError, match="no model"):
        registry.load_scorer("no_such_model", runtime="onnx")


BLOCK_TORCH = textwrap.dedent("""
    import importlib.abc, json, sys
    class NoTorch(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "torch" or name.startswith("torch."):
                raise ImportError("torch is blocked in this test")
            return None
    sys.meta_path.insert(0, NoTorch())
    sys.modules["torch"] = None
    import numpy as np
    from rg_planner.learn import registry
    assert registry.default_runtime() == "onnx"  # torch is found no more
    from rg_planner.scoring import ScorerProvider
    prov = ScorerProvider.learned("unified", per_object=True)  # the service's path, default runtime
    s, g = (np.array(json.loads(a)) for a in sys.argv[1:3])
    out = {name: prov.models[name].score("cube", s, g).tolist() for name in sorted(prov.models)}
    loaded = sorted(m for m in sys.modules if m == "torch" or m.startswith("torch."))
    print(json.dumps({"scores": out, "torch_modules": loaded, "torch_entry": repr(sys.modules.get("torch"))}))
""")


def test_onnx_scorer_scores_without_torch():
    s, g = random_pairs(20, 5)
    proc = subprocess.run([sys.executable, "-c", BLOCK_TORCH, json.dumps(s.tolist()), json.dumps(g.tolist())],
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["torch_modules"] == ["torch"] and res["torch_entry"] == "None"  # only our blocking entry
    assert sorted(res["scores"]) == SHIPPED
    for name, scores in res["scores"].items():
        ref = registry.load_scorer(name, runtime="torch").score("cube", s, g)
        assert np.max(np.abs(np.array(scores) - ref)) <= TOL, name


def test_not_an_exported_model_is_refused(tmp_path):
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["logits"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1])])
    path = tmp_path / "foreign.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)]), path)
    with pytest.raises(ValueError, match="not an exported"):
        OnnxScorer(path)
