"""train_all (skip / resume), the model card, and the fresh-pair check, on a tiny model trained
for a second on a tiny synthetic dataset (the real simulator runs the fresh episodes)."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from rg_lab.train import card, fresh, train_all
from rg_lab.data.dataset import PairTable, ShardMeta, episode_ids, write_shard
from rg_common.quat import quat_angle_many
from rg_lab.data.sampling import sample_pairs, shard_rng

PHYSICS = {"timestep_s": 0.0002, "substeps": 50}
TINY = ("--epochs 2 --steps-per-epoch 3 --batch-size 32 --points 16 --point-widths 8,8,8 --head-widths 8 "
        "--cloud-samples 1 --cloud-copies 2")


def _synthetic(folder, n, shard):
    """Cube pairs labelled by a known rule (relative rotation < 60 deg), generator seed 3."""
    s, g = sample_pairs(shard_rng(3, "cube", shard), n)
    label = (quat_angle_many(s[:, 3:], g[:, 3:]) < math.radians(60)).astype(int)
    t = PairTable.build("cube", s, g, label, episode_ids=episode_ids(shard, n))
    write_shard(folder, t, ShardMeta("cube", 3, "synthetic rule", PHYSICS, shard_index=shard))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("shipped")
    data, models, runs = root / "data", root / "models", root / "runs"
    for k in range(2):
        _synthetic(data, 120, k)
    argv = ["--data", str(data), "--out", str(models), "--models", "cube", "--parallel", "1", "--threads", "1",
            "--max-time-s-object", "20", "--runs", str(runs), "--train-args", TINY]
    assert train_all.main(argv) == 0
    return {"root": root, "data": data, "models": models, "runs": runs, "argv": argv}


@pytest.mark.slow
def test_train_all_writes_a_complete_sidecar_and_the_card(trained):
    models = trained["models"]
    side = json.loads((models / "cube.json").read_text())
    assert side["complete"] and side["cloud_source"] == "sim" and side["file_bytes"] == (models / "cube.pt").stat().st_size
    files = side["dataset"]["files"]
    assert [f["name"] for f in files] == ["cube-00000.parquet", "cube-00001.parquet"]
    assert sum(f["rows"] for f in files) == side["data"]["rows"] == 240
    # the shards' recorded shapes (the fixture's shards are written without a digest)
    assert side["data"]["object_geometries"] == {"cube": ["unrecorded"]}
    assert all(f["sha256"] == train_all.file_sha256(trained["data"] / f["name"]) for f in files)
    assert side["settings"]["max_time_s"] == 20 and side["settings"]["model"]["n_points"] == 16
    text = (models / card.CARD_NAME).read_text()
    assert text == card.render_card(models)
    assert f"ROC AUC **{side['metrics']['auc']:.3f}**" in text
    assert "240 pose pairs" in text and "below the issue's 20 000-pair target" in text
    assert "precision on fresh pairs not measured" in text


def test_training_metrics_are_those_of_the_planners_scores(trained):
    """The sidecar's validation metrics (computed in the training loop) equal those of the saved
    weights scored through train_all's sidecar path (``revalidate.validation_metrics``: recorded
    shards, rebuilt split, the planner's scorer). The one-second model here scores too flatly to
    expose a correction applied twice; ``test_train``'s pipeline test, on a learnt rule, does."""
    from rg_lab.train import revalidate

    side = json.loads((trained["models"] / "cube.json").read_text())
    assert side["prior_correction"]["offsets"]["cube"] != 0.0  # the rule's positive rate is not 1/2
    got = revalidate.validation_metrics(trained["models"] / "cube.pt", side)
    for key in ("auc", "accuracy", "precision", "recall", "accuracy@0.75", "precision@0.75", "recall@0.75"):
        assert got[key] == pytest.approx(side["metrics"][key], abs=1e-6, nan_ok=True), key


def test_revalidate_rewrites_the_metrics_and_refuses_changed_shards(trained, tmp_path):
    import shutil

    from rg_lab.train import revalidate

    models, data = tmp_path / "models", tmp_path / "data"
    shutil.copytree(trained["models"], models)
    shutil.copytree(trained["data"], data)
    side_path = models / "cube.json"
    side = json.loads(side_path.read_text())
    side["dataset"]["dir"] = str(data)
    want = copy.deepcopy(side["metrics"])
    side["metrics"]["accuracy"] = 0.0
    side_path.write_text(json.dumps(side))
    assert revalidate.main(["--models", str(models), "cube"]) == 0
    again = json.loads(side_path.read_text())
    assert again["metrics"]["accuracy"] == pytest.approx(want["accuracy"]) and again["metrics_at_training"]["accuracy"] == 0.0
    assert again["revalidated_utc"] and (models / card.CARD_NAME).read_text() == card.render_card(models)
    # a shard that is not the one trained on: refused, sidecar untouched
    shard = data / "cube-00001.parquet"
    shard.write_bytes(shard.read_bytes() + b"x")
    before = side_path.read_text()
    with pytest.raises(ValueError, match="shards changed"):
        revalidate.revalidate(models / "cube.pt")
    assert side_path.read_text() == before


def test_train_all_skips_finished_models_and_resumes_interrupted_ones(trained, capsys):
    models, argv = trained["models"], trained["argv"]
    pt, side_path = models / "cube.pt", models / "cube.json"
    before = (pt.stat().st_mtime_ns, side_path.read_text())
    assert train_all.main(argv) == 0
    assert "[cube] skipped" in capsys.readouterr().out
    assert (pt.stat().st_mtime_ns, side_path.read_text()) == before
    # stopped while training (sidecar not marked complete, checkpoint present): continue, not skip
    side = json.loads(before[1])
    side.pop("complete")
    side_path.write_text(json.dumps(side))
    assert train_all.main(argv) == 0
    out = capsys.readouterr().out
    assert "resuming" in out and "resumed from" in out
    again = json.loads(side_path.read_text())
    assert again["complete"] and again["epochs_run"] == side["epochs_run"]
    assert again["history"] == side["history"]


@pytest.mark.slow
def test_train_all_warm_start_records_its_source(trained, tmp_path):
    """--init-from DIR: the sidecar names DIR/<name>.pt (relative where it can be) and its SHA-256;
    a folder without the model is refused before anything trains."""
    init = trained["models"]
    out = tmp_path / "warm"
    argv = [*trained["argv"], "--out", str(out), "--runs", str(tmp_path / "runs"), "--init-from", str(init), "--no-card"]
    assert train_all.main(argv) == 0
    side = json.loads((out / "cube.json").read_text())
    assert side["warm_start"]["sha256"] == train_all.file_sha256(init / "cube.pt")
    assert side["settings"]["init_from"] == side["warm_start"]["file"] and side["warm_start"]["file"].endswith("cube.pt")
    card.write_card(out)
    assert f"**Warm start**: from `{side['warm_start']['file']}`" in (out / card.CARD_NAME).read_text()
    with pytest.raises(SystemExit, match="no cube.pt"):
        train_all.main([*argv, "--force", "--init-from", str(tmp_path / "empty")])


def _sidecar(rows, auc):
    per = {o: {"n": 40, "positives": 9, "auc": 0.81 + i / 100, "accuracy": 0.7, "precision": 0.6, "recall": 0.5}
           for i, o in enumerate(("cube", "mug"))}
    return {
        "name": "unified", "target": "unified", "objects": ["cube", "mug", "rectangular"], "parameters": 1234,
        "best_epoch": 3, "epochs_run": 5, "train_time_s": 12.5, "device": "cpu", "torch": "x", "code_version": "test",
        "created_utc": "2000-01-01T00:00:00+00:00", "cloud_source": "sim",
        "metrics": {"n": 80, "positives": 18, "auc": auc, "accuracy": 0.7125, "precision": 0.55, "recall": 0.61,
                    "accuracy@0.75": 0.8, "precision@0.75": 0.875, "recall@0.75": 0.4, "per_object": per},
        "data": {"shards": 4, "rows": rows, "positives": 100, "train_rows": rows - 80, "val_rows": 80,
                 "train_groups": 300, "val_groups": 33, "by_object": {"cube": 200, "mug": 200},
                 "by_source": {"sampled": 350, "rebalanced": 50}, "generator_seeds": [0],
                 "controller_versions": ['rg-controller 0.1.0 aim-and-roll {"max_steps": 600}'],
                 "physics": ['{"engine": "mujoco 9", "substeps": 50, "timestep_s": 0.0002}']},
        "settings": {"epochs": 100, "batch_size": 256, "lr": 0.001, "weight_decay": 0.0, "patience": 8, "val_fraction": 0.1,
                     "seed": 0, "augment": True, "cloud_samples": 4, "cloud_copies": 16, "max_time_s": 600.0,
                     "model": {"n_points": 256, "point_widths": [64, 128, 256], "head_widths": [128, 64],
                               "pooling": "meanmax", "pose_features": True, "dropout": 0.0}},
    }


def test_card_renders_sidecar_metrics_and_limitations(tmp_path):
    (tmp_path / "unified.pt").write_bytes(b"0" * 2048)
    (tmp_path / "unified.json").write_text(json.dumps(_sidecar(400, 0.8771)))
    text = card.render_card(tmp_path)
    for s in ("ROC AUC **0.877**", "| 0.75 (planner) | 0.800 | 0.875 | 0.400 |", "| cube | 40 | 9 | 0.810 |",
              "| mug | 40 | 9 | 0.820 |", "1 234 parameters", "mujoco 9, timestep 0.2 ms, 50 substeps",
              "rg-controller 0.1.0 aim-and-roll (config sha1", "350 sampled + 50 rebalanced",
              "Unified validation ROC AUC >= 0.85: **met** (0.877)", "no validation rows of rectangular",
              "trained on 400 pose pairs, below the issue's 20 000-pair target", "early stopping",
              "does not list its data files", "Folder: 2 files"):
        assert s in text, s
    assert "Hold model" not in text
    with_hold = _sidecar(400, 0.8771)
    with_hold["hold"] = {"fractions": [0.5, 1.0], "objects": ["cube", "mug"], "parameters": 40_673, "train_attempts": 900,
                         "metrics": {"n": 100, "auc": 0.961, "per_object": {"cube": {"auc": 0.95}, "mug": {"auc": 0.97}}}}
    (tmp_path / "unified.json").write_text(json.dumps(with_hold))
    assert ("P(grasp holds) at fractions [0.5, 1.0] of the start-goal path, trained on 900 grasp attempts of cube, mug; "
            "validation (100 attempts) ROC AUC 0.961 (per object: cube 0.950, mug 0.970)") in card.render_card(tmp_path)
    big = _sidecar(25_000, 0.70)
    (tmp_path / "unified.json").write_text(json.dumps(big))
    text = card.render_card(tmp_path)
    assert "20 000-pair target" not in text and "**NOT met** (0.700)" in text
    # fresh results: shown, judged against the target, stale once the weights change
    doc = {"model": "unified", "model_sha256": card.file_sha256(tmp_path / "unified.pt"), "threshold": 0.75, "seed": 7,
           "steps": 600, "controller_matches_training": True,
           "results": {"cube": fresh.fresh_metrics(np.array([1, 1, 0, 0, 1]), np.array([0.9, 0.8, 0.95, 0.1, 0.2]))}}
    (tmp_path / "unified.fresh.json").write_text(json.dumps(doc))
    text = card.render_card(tmp_path)
    assert "| cube | 5 | 3 (60.0 %) | 3 | 0.667 (0.21-0.94) |" in text
    assert "precision@0.75 >= 0.8: **NOT met** (0.667, 3 predicted reachable)" in text
    assert "only 3 of 5 pairs predicted reachable" in text and "stale" not in text
    (tmp_path / "unified.pt").write_bytes(b"1" * 2048)
    assert "fresh-pair results are stale" in card.render_card(tmp_path)
    # a sidecar without weights and weights without a sidecar are both visible
    (tmp_path / "mug.pt").write_bytes(b"0")
    copy_side = copy.deepcopy(big)
    (tmp_path / "cube.json").write_text(json.dumps(copy_side))
    text = card.render_card(tmp_path)
    assert "`mug`: shipped without a sidecar" in text and "`cube`: sidecar without weights" in text


def test_per_kind_shares_and_their_card_table(tmp_path):
    kinds = ["rotation", "rotation", "goal", "goal", "goal"]
    y = np.array([1, 0, 1, 0, 0])
    p = np.array([0.9, 0.8, 0.2, 0.1, 0.95])
    by = fresh.per_kind_metrics(kinds, y, p, 0.75)
    assert by["rotation"]["pairs"] == 2 and by["rotation"]["share_above_threshold"] == 1.0
    assert by["rotation"]["precision"] == 0.5 and by["goal"]["share_above_threshold"] == pytest.approx(1 / 3)
    assert by["goal"]["precision"] == 0.0 and by["goal"]["recall"] == 0.0
    m = fresh.fresh_metrics(y, p)
    m["by_kind"] = by
    text = "\n".join(card._fresh_section({"threshold": 0.75, "seed": 1, "steps": 600, "distribution": "planner",
                                           "results": {"cube": m}}, True))
    assert "the planner's own edges" in text
    assert "| cube | rotation | 2 | 50.0 % | 100 % | 0.500 |" in text and "| cube | goal | 3 | 33.3 % | 33 % | 0.000 |" in text


def test_fresh_metrics_counts_are_consistent():
    y = np.array([1, 0, 1, 1, 0, 0, 1, 0])
    p = np.array([0.9, 0.8, 0.76, 0.2, 0.1, 0.74, 0.75, 0.3])
    m = fresh.fresh_metrics(y, p, requested=10)
    assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (3, 1, 1, 3) and m["predicted_positive"] == 4
    assert m["precision"] == 0.75 and m["recall"] == 0.75 and m["positives"] == 4 and m["pairs"] == 8
    lo, hi = m["precision_ci95"]
    assert lo < 0.75 < hi
    assert "only 8 of 10 pairs usable" in m["note"] and "rough estimate" in m["note"]
    none = fresh.fresh_metrics(np.array([0, 0]), np.array([0.1, 0.2]))
    assert none["precision"] is None and none["auc"] is None and "precision undefined" in none["note"]


@pytest.mark.slow
def test_fresh_simulates_scores_and_writes_json(trained, monkeypatch):
    """Four fresh pairs of 20 control steps through datagen's episodes in the real simulator."""
    import importlib; importlib.import_module("rg_lab.batch")  # always installed in the workspace: fail, never skip
    import importlib; importlib.import_module("rg_controller.policy")  # always installed in the workspace: fail, never skip
    models, root = trained["models"], trained["root"]
    pt = models / "cube.pt"
    with pytest.raises(ValueError, match="not fresh"):
        fresh.check_model(str(pt), pairs=4, seed=3, steps=20, processes=1, cache=root / "fresh", log=lambda s: None)
    argv = ["--model", str(pt), "--pairs", "4", "--steps", "20", "--processes", "1", "--cache", str(root / "fresh")]
    assert fresh.main(argv) == 0
    doc = json.loads((models / "cube.fresh.json").read_text())
    assert doc["model"] == "cube" and doc["seed"] == fresh.DEFAULT_SEED and doc["training_generator_seeds"] == [3]
    assert doc["model_sha256"] == card.file_sha256(pt) and doc["steps"] == 20
    r = doc["results"]["cube"]
    assert r["pairs"] == 4
    assert r["tp"] + r["fp"] + r["fn"] + r["tn"] == 4 and r["tp"] + r["fp"] == r["predicted_positive"]
    assert r["tp"] + r["fn"] == r["positives"] and r["positive_rate"] == r["positives"] / 4
    assert r["episodes"] - r["grasp_failures"] - r["unhealthy"] >= 4
    text = (models / card.CARD_NAME).read_text()
    assert "**Fresh pairs**" in text and "| cube | 4 |" in text and text == card.render_card(models)
    # the simulated pairs are cached: a second run reuses them and gives the same numbers
    assert fresh.main(argv) == 0
    assert json.loads((models / "cube.fresh.json").read_text())["results"]["cube"] == r
    # the planner's own edges: another cache folder, the kinds of the pairs reported
    assert fresh.main(argv + ["--distribution", "planner", "--out", str(root / "planner.json"), "--no-card"]) == 0
    doc = json.loads((root / "planner.json").read_text())
    by = doc["results"]["cube"]["by_kind"]
    assert doc["distribution"] == "planner" and sum(k["pairs"] for k in by.values()) == 4
    assert set(by) <= {"rotation", "translation", "weighted", "goal", "uniform"}
    assert (root / "fresh" / f"seed{fresh.DEFAULT_SEED}-pairs4-steps20-planner").is_dir()
    # cached pairs simulated with another grasp force are refused, not mixed in
    from rg_lab.data import datagen

    real = datagen.sim_physics()
    monkeypatch.setattr(datagen, "sim_physics", lambda: {**real, datagen.GRASP_FORCE_KEY: 9.0})
    with pytest.raises(RuntimeError, match="other physics"):
        fresh.main(argv)


def test_card_flags_models_trained_on_another_controllers_labels():
    from rg_lab.data.datagen import controller_version
    from rg_lab.train.card import stale_lines

    now = controller_version()
    assert stale_lines({"cube": {"data": {"controller_versions": [now]}}, "mug": None}) == []
    lines = stale_lines({"cube": {"data": {"controller_versions": ["rg-controller 0.1.0 aim-and-roll {}"]}},
                         "mug": {"data": {"controller_versions": [now]}}})
    assert lines and lines[0].startswith("**Stale: cube.**")


def test_card_flags_models_trained_with_another_grasp_force():
    from rg_lab.data.datagen import GRASP_FORCE_KEY, physics_matches, sim_physics
    from rg_lab.train.card import stale_lines

    now = sim_physics()
    assert physics_matches(now, now)
    other = {**now, GRASP_FORCE_KEY: now[GRASP_FORCE_KEY] + 1.0}
    assert not physics_matches(other, now)
    unrecorded = {k: v for k, v in now.items() if k != GRASP_FORCE_KEY}  # data from before the key: 2 N
    assert physics_matches(unrecorded, {**now, GRASP_FORCE_KEY: 2.0})
    assert not physics_matches(unrecorded, {**now, GRASP_FORCE_KEY: 4.0})
    sides = {"cube": {"data": {"physics": [json.dumps(other)]}}, "mug": {"data": {"physics": [json.dumps(now)]}}}
    lines = stale_lines(sides)
    assert lines and lines[0].startswith("**Stale: cube.**") and "physics" in lines[0]


def test_the_shipped_models_were_simulated_with_the_installed_physics():
    """The grasp force (or the time step) changed without relabelling makes every label stale."""
    from pathlib import Path

    from rg_lab.data.datagen import physics_matches, sim_physics

    models = Path(__file__).resolve().parents[2] / "services" / "planner" / "src" / "rg_planner" / "models"
    now = sim_physics()
    for name in ("cube", "cube_w_opening", "mug", "rectangular", "unified"):
        for text in json.loads((models / f"{name}.json").read_text())["data"]["physics"]:
            assert physics_matches(json.loads(text), now), f"{name}: labels simulated with {text}, installed {now}"


def test_the_shipped_models_were_labelled_by_the_installed_controller():
    """A changed ControllerConfig default (or a new field that is not listed as version-neutral
    at its off value) makes every shipped model stale: this catches it where it is made."""
    import json
    from pathlib import Path

    from rg_lab.data.datagen import controller_version

    models = Path(__file__).resolve().parents[2] / "services" / "planner" / "src" / "rg_planner" / "models"
    now = controller_version()
    for name in ("cube", "cube_w_opening", "mug", "rectangular", "unified"):
        recorded = json.loads((models / f"{name}.json").read_text())["data"]["controller_versions"]
        assert recorded == [now], f"{name}: trained on labels of another controller ({recorded[0][:200]} ...)"


def test_an_option_listed_version_neutral_leaves_the_version_unchanged_only_while_off(monkeypatch):
    from dataclasses import replace

    from rg_controller.core import ControllerConfig
    from rg_controller.core import config as config_mod
    from rg_lab.data.datagen import controller_version

    default = ControllerConfig()
    before = controller_version(default)
    assert '"contact_loss_steps": 1' in before  # an option that is off (1 = no hysteresis)
    listed = dict(config_mod.VERSION_NEUTRAL_OFF)  # the options listed today (their off values)
    monkeypatch.setattr(config_mod, "VERSION_NEUTRAL_OFF", {**listed, "contact_loss_steps": 1})
    assert '"contact_loss_steps"' not in controller_version(default)  # off: left out
    on = controller_version(replace(default, contact_loss_steps=5))
    assert '"contact_loss_steps": 5' in on and on != controller_version(default)  # on: part of the version
    monkeypatch.setattr(config_mod, "VERSION_NEUTRAL_OFF", listed)
    assert controller_version(default) == before
    for name in listed:  # every option listed today is out of the version while off
        assert f'"{name}"' not in before


def test_card_flags_models_whose_objects_changed_shape_since_labelling():
    from rg_common.object_geometry import geometry_digest
    from rg_lab.train.card import geometry_stale, geometry_stale_lines

    cube, mug = geometry_digest("cube"), geometry_digest("mug")
    # recorded digests equal to the installed shapes: current
    assert geometry_stale({"data": {"object_geometries": {"cube": [cube], "mug": [mug]}}}) == []
    # a recorded digest that differs: stale, whatever the object
    assert geometry_stale({"data": {"object_geometries": {"cube": ["0123456789ab"], "mug": [mug]}}}) == ["cube"]
    # none recorded (older shards): stale only for the objects whose model changed before the digests
    assert geometry_stale({"data": {"object_geometries": {"cube": ["unrecorded"], "mug": ["unrecorded"]}}}) == ["mug"]
    assert geometry_stale({"objects": ["cube", "cube_w_opening", "rectangular"]}) == ["cube_w_opening"]
    lines = geometry_stale_lines({"unified": {"objects": ["cube", "mug"]}, "cube": {"objects": ["cube"]}})
    assert lines and lines[0].startswith("**Object shapes changed since labelling: unified (mug).**")
    # a different shape gives a different digest
    assert len({geometry_digest(n) for n in ("cube", "cube_w_opening", "mug", "rectangular")}) == 4
