"""The shipped classifier weights (``rg_planner/models/``): present where the planner's defaults
need them, small, documented, and as good as their sidecars say.

For every model in the package folder: its sidecar exists and lists the shards it was trained on
(``train_all.py`` writes that), the shards are the committed ones (same SHA-256), and rebuilding
the validation split exactly as ``train.py`` did (same shards in the same order, same object
filter, ``split_by_group`` with the sidecar's seed and fraction) and scoring it through
``registry.load_scorer`` (the planner's path: the seed-0 sampler cloud, farthest-point sampled)
reproduces the sidecar's ROC AUC and accuracy. A model shipped without sidecar or data fails
here; so does the planner's default (``--scorer learned --model unified``) when no such model is
shipped.

``RG_CHECK_MODELS_DIR`` points these checks at another folder (e.g. freshly trained models
before they are copied into the package).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import pytest
from rg_planner.learn import registry
from rg_lab.train.card import CARD_NAME, FRESH_SUFFIX, MAX_FOLDER_BYTES, render_card
from rg_lab.data.dataset import read_dataset
from rg_lab.train.train import evaluate, split_by_group
from rg_lab.train.train_all import file_sha256, resolve_data_dir

MODELS_DIR = Path(os.environ.get("RG_CHECK_MODELS_DIR") or registry.PACKAGE_MODELS_DIR)
TOLERANCE = 0.02


def _names(suffix: str) -> set[str]:
    if not MODELS_DIR.is_dir():
        return set()
    return {p.name[: -len(suffix)] for p in MODELS_DIR.glob(f"*{suffix}")
            if not p.name.startswith(".") and not p.name.endswith(FRESH_SUFFIX)}


WEIGHTS = _names(registry.MODEL_SUFFIX)
SHIPPED = sorted(WEIGHTS | _names(registry.SIDECAR_SUFFIX))
"""Every model the folder holds weights or a sidecar of (a lone sidecar is a failure too)."""


def test_the_planners_default_model_is_shipped():
    """``rg-planner`` starts with ``--scorer learned --model unified``: without that model in the
    package it refuses to start (unless told ``--scorer synthetic``)."""
    from rg_planner import app
    from rg_planner.scoring import SOURCE_LEARNED

    p = argparse.ArgumentParser()
    app.add_args(p)
    defaults = p.parse_args([])
    if defaults.scorer != SOURCE_LEARNED:
        return
    assert defaults.model in WEIGHTS, (
        f"the planner's default model {defaults.model!r} is not shipped in {MODELS_DIR} (found: {sorted(WEIGHTS) or 'none'}); "
        "train it: rg lab train-all --data data/reach --out services/planner/src/rg_planner/models")
    if MODELS_DIR == registry.PACKAGE_MODELS_DIR:
        assert defaults.model in registry.available_models()


def test_models_folder_is_small():
    if not MODELS_DIR.is_dir():
        return
    files = [p for p in MODELS_DIR.rglob("*") if p.is_file()]
    total = sum(p.stat().st_size for p in files)
    assert total < MAX_FOLDER_BYTES, f"{MODELS_DIR} holds {total / 2**20:.1f} MB (limit 20 MB): {[p.name for p in files]}"


def test_model_card_is_present_and_current():
    if not SHIPPED:
        return
    card = MODELS_DIR / CARD_NAME
    assert card.is_file(), f"models shipped without {CARD_NAME}: rg lab card --models {MODELS_DIR}"
    assert card.read_text() == render_card(MODELS_DIR), (
        f"{card} is out of date with the sidecars: rg lab card --models {MODELS_DIR}")


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_reproduces_its_validation_metrics(name):
    pt = MODELS_DIR / f"{name}{registry.MODEL_SUFFIX}"
    side_path = MODELS_DIR / f"{name}{registry.SIDECAR_SUFFIX}"
    assert pt.is_file(), f"{side_path.name} without weights {pt.name}"
    assert side_path.is_file(), f"{pt.name} is shipped without its sidecar {side_path.name}"
    side = json.loads(side_path.read_text())
    assert side.get("complete"), f"{name}: training did not finish (train_all.py marks the sidecar complete)"
    assert side.get("file_bytes") == pt.stat().st_size, f"{name}: the weights were replaced without their sidecar"
    assert side.get("cloud_source") == "sim", f"{name}: trained on {side.get('cloud_source')!r} clouds, not the planner's"
    ds_info = side.get("dataset")
    assert ds_info and ds_info.get("files"), f"{name}: the sidecar does not list its training shards"

    # the committed shards, unchanged
    data_dir = resolve_data_dir(ds_info["dir"])
    paths = [data_dir / f["name"] for f in ds_info["files"]]
    missing = [p.name for p in paths if not p.is_file()]
    assert not missing, f"{name}: training shards missing from {data_dir}: {missing}"
    changed = [p.name for p, f in zip(paths, ds_info["files"]) if file_sha256(p) != f["sha256"]]
    assert not changed, f"{name}: shards changed since training: {changed}"

    # the validation split, rebuilt as train.py drew it
    table = read_dataset(paths, ds_info.get("objects_filter")).table
    table = table.select(np.isin(table.object, side["objects"]))
    data, settings, want = side["data"], side["settings"], side["metrics"]
    assert len(table) == data["rows"]
    _, val = split_by_group(table.group_keys(), settings["val_fraction"], settings["seed"])
    assert len(val) == data["val_rows"] == want["n"]
    labels, objects = table.label[val], table.object[val]
    assert int(labels.sum()) == want["positives"]

    # scored through the planner's path
    scorer = registry.load_scorer(str(pt))
    assert scorer.n_points == settings["model"]["n_points"]
    probs = np.empty(len(val))
    for o in sorted(set(objects.tolist())):
        sel = objects == o
        probs[sel] = scorer.score(o, table.start[val][sel], table.goal[val][sel])
    got = evaluate(labels, probs, objects)
    # objects whose shape changed since their labels were simulated get other clouds from the
    # planner now: their scores cannot reproduce; the card must say so instead
    from rg_lab.train.card import geometry_stale

    reshaped = set(geometry_stale(side))
    if reshaped:
        assert f"{name} ({', '.join(sorted(reshaped))})" in (MODELS_DIR / CARD_NAME).read_text(), (
            f"{name}: the card does not flag the changed shapes of {sorted(reshaped)}")
    else:
        for key in ("auc", "accuracy", "accuracy@0.75"):
            assert got[key] == pytest.approx(want[key], abs=TOLERANCE), f"{name}: validation {key}"
    for o, m in (want.get("per_object") or {}).items():
        if m.get("auc") is not None and o not in reshaped:
            assert got["per_object"][o]["auc"] == pytest.approx(m["auc"], abs=TOLERANCE), f"{name}: {o} validation AUC"
