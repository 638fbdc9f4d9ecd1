"""Train the shipped models: the unified model (all training objects) and one model per object,
then write the model card.

    rg lab train-all --data data/reach --out services/planner/src/rg_planner/models \\
        [--max-time-s-unified 600] [--max-time-s-object 300] [--parallel 2] [--threads 1] \\
        [--models unified cube ...] [--train-args "--epochs 100 ..."] [--force]

* **What**: ``unified`` (every object in the data except the unseen test object: cube,
  cube_w_opening, mug, rectangular, rectangular2) and ``cube``, ``cube_w_opening``, ``mug``,
  ``rectangular`` (``--models`` picks a subset). Each is ``train.train`` with the same settings
  (``TrainConfig`` defaults, or ``--train-args``: any of ``rg lab train``'s
  model / optimisation options, e.g. ``"--epochs 50 --points 128"``) and its own wall-time cap
  (``--max-time-s-unified`` / ``--max-time-s-object``, checked before each epoch).
* **How**: up to ``--parallel`` models at once, each in its own process with ``--threads`` torch
  threads; epoch lines are printed with the model's name in front.
* **Frozen data**: the shard list is taken once at start, so shards that a running collection adds
  meanwhile are not half-used; each sidecar gets a ``dataset`` section (folder, relative to the
  repository root when inside it; every shard's name, row count and SHA-256) from which
  ``tests/learn/test_shipped_models.py`` rebuilds the exact validation split.
* **Resumable**: a model whose ``.pt`` and ``.json`` exist is skipped (``--force`` retrains it from
  scratch) - unless its sidecar is not marked ``complete`` and its checkpoint
  (``--runs``/NAME/checkpoint.pt) exists, i.e. this script was stopped while training it: then
  training continues from the checkpoint (its time cap counts the time already spent).
* **Warm start** (``--init-from DIR``): each model begins from ``DIR/<name>.pt`` (same network
  settings), e.g. the previous models when new labels are few; recorded as ``warm_start``.
* **Card**: ``MODEL_CARD.md`` in ``--out`` (``rg_lab.train.card``) after the last model.
* **ONNX**: each retrained model's ``NAME.onnx`` is exported again (``refresh_onnx``; with the
  planner's ``export`` extra installed, else the stale exports are named with the command).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rg_lab.train.card import file_sha256

UNIFIED = "unified"
OBJECT_MODELS = ("cube", "cube_w_opening", "mug", "rectangular")
ALL_MODELS = (UNIFIED, *OBJECT_MODELS)
DEFAULT_RUNS = Path("runs") / "train_all"
REPO_ROOT = Path(__file__).resolve().parents[4]
"""The checkout's root (``services/planner/src/rg_planner/learn/`` is five levels below)."""
SIDECAR_SUFFIX = ".json"
MODEL_SUFFIX = ".pt"


# ------------------------------------------------------------------------ helpers
def repo_relative(path: str | os.PathLike) -> str:
    """``path`` relative to the repository root when it lies inside it, else absolute."""
    p = Path(path).resolve()
    try:
        return p.relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(p)


def resolve_data_dir(recorded: str) -> Path:
    """The folder a sidecar's ``dataset.dir`` names (relative ones are under the repository root)."""
    p = Path(recorded)
    return p if p.is_absolute() else REPO_ROOT / p


def read_sidecar(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def model_objects(name: str) -> list[str] | None:
    """The objects a model's shards are read for (None: all, as ``train.main`` does for unified)."""
    return None if name == UNIFIED else [name]


def train_config_from(train_args: str):
    """A ``TrainConfig`` from ``rg lab train`` options (its parser, its defaults)."""
    from rg_lab.train.train import build_parser, config_from_args

    argv = ["--data", "unused", "--object", UNIFIED, "--out", "unused.pt", *shlex.split(train_args)]
    a = build_parser().parse_args(argv)
    for opt in ("clouds", "device", "checkpoint", "threads"):
        if getattr(a, opt) not in (None, False):
            raise ValueError(f"--{opt} is a train_all option, not one for --train-args")
    return config_from_args(a)


# ------------------------------------------------------------------------ one model
def train_one(job: dict[str, Any]) -> dict[str, Any]:
    """Train one model (runs in a worker process); returns a short summary. ``job`` is plain data
    (picklable): name, out, files, data_dir, settings, max_time_s, threads, device, checkpoint,
    resume, clouds."""
    import torch

    from rg_lab.data.dataset import read_dataset
    from rg_lab.train.train import TrainConfig, folder_cloud_source, sim_cloud_source, train

    name = job["name"]

    def log(msg: str) -> None:
        print(f"[{name}] {msg}", flush=True)

    before = torch.get_num_threads()
    if job.get("threads"):
        torch.set_num_threads(int(job["threads"]))
    try:
        cfg = _config_from_dict(TrainConfig, job["settings"])
        cfg = replace(cfg, max_time_s=job["max_time_s"])
        if cfg.init_from:  # recorded relative to the checkout, loaded from wherever this runs
            cfg = replace(cfg, init_from=str(resolve_data_dir(cfg.init_from)))
        files = [Path(job["data_dir"]) / f for f in job["files"]]
        data = read_dataset(files, model_objects(name))
        source = folder_cloud_source(job["clouds"]) if job.get("clouds") else sim_cloud_source
        out = Path(job["out"])
        t0 = time.monotonic()
        kw = dict(cloud_source=source, checkpoint=job["checkpoint"], device=job.get("device"), progress=False, log=log)
        try:
            side = train(data, name, out, cfg, resume=job["resume"], **kw)
        except ValueError as e:
            if "other settings or data" not in str(e):
                raise
            log(f"{e}; training afresh")
            side = train(data, name, out, cfg, resume=False, **kw)
        side["dataset"] = {
            "dir": repo_relative(job["data_dir"]),
            "objects_filter": model_objects(name),
            "files": [{"name": f.name, "rows": int(r), "sha256": file_sha256(f)}
                      for f, r in zip(data.paths, _rows_per_file(data.paths, model_objects(name)))],
        }
        if cfg.init_from:
            side["settings"]["init_from"] = repo_relative(cfg.init_from)
            side["warm_start"] = {"file": repo_relative(cfg.init_from), "sha256": file_sha256(Path(cfg.init_from))}
        side["cloud_source"] = f"folder {Path(job['clouds']).name}" if job.get("clouds") else "sim"
        side["file_bytes"] = out.stat().st_size
        side["train_all"] = {"max_time_s": job["max_time_s"], "threads": job.get("threads"),
                             "wall_s_this_run": round(time.monotonic() - t0, 1)}
        side["complete"] = True
        tmp = out.with_name(f".{out.stem}.json.tmp")
        tmp.write_text(json.dumps(side, indent=2) + "\n")
        tmp.replace(out.with_suffix(SIDECAR_SUFFIX))
        m = side.get("metrics") or {}
        return {"name": name, "ok": True, "auc": m.get("auc"), "accuracy": m.get("accuracy"),
                "epochs": side.get("epochs_run"), "train_time_s": side.get("train_time_s")}
    finally:
        torch.set_num_threads(before)


def _rows_per_file(paths, objects: list[str] | None) -> list[int]:
    """Rows each shard gives the reader (after its object filter)."""
    import numpy as np

    from rg_lab.data.dataset import read_shard

    out = []
    for p in paths:
        t, _ = read_shard(p)
        out.append(len(t) if objects is None else int(np.sum(np.isin(t.object, objects))))
    return out


def _config_from_dict(cls, d: dict[str, Any]):
    from rg_planner.learn.model import ModelConfig

    d = dict(d)
    d["model"] = ModelConfig.from_dict(d["model"])
    return cls(**d)


def _worker_init(threads: int | None) -> None:
    if threads:
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(threads)


# ------------------------------------------------------------------------ planning the run
def plan_jobs(a: argparse.Namespace, log=print) -> list[dict[str, Any]]:
    from rg_lab.data.dataset import shard_paths

    data_dir = Path(a.data).resolve()
    out_dir = Path(a.out)
    runs = Path(a.runs)
    cfg = train_config_from(a.train_args)
    settings = cfg.to_dict()
    all_files = shard_paths(data_dir)
    present = {p.name.rsplit("-", 1)[0] for p in all_files}
    jobs = []
    for name in a.models:
        pt, side_path = out_dir / f"{name}{MODEL_SUFFIX}", out_dir / f"{name}{SIDECAR_SUFFIX}"
        checkpoint = runs / name / "checkpoint.pt"
        side = read_sidecar(side_path) if side_path.is_file() else None
        if not a.force and pt.is_file() and side is not None:
            if side.get("complete") or not checkpoint.is_file():
                log(f"[{name}] skipped: {pt} and its sidecar exist (--force retrains)")
                continue
            log(f"[{name}] {pt} exists but its training was interrupted: resuming from {checkpoint}")
        if name != UNIFIED and name not in present:
            log(f"[{name}] skipped: no shards of {name!r} in {data_dir}")
            continue
        files = all_files if name == UNIFIED else shard_paths(data_dir, [name])
        if a.force:
            checkpoint.unlink(missing_ok=True)
        job_settings = settings
        if a.init_from:
            init = Path(a.init_from) / f"{name}{MODEL_SUFFIX}"
            if not init.is_file():
                raise SystemExit(f"--init-from {a.init_from}: no {init.name} there")
            job_settings = {**settings, "init_from": repo_relative(init)}
        jobs.append({
            "name": name, "out": str(pt), "files": [p.name for p in files], "data_dir": str(data_dir),
            "settings": job_settings,
            "max_time_s": a.max_time_s_unified if name == UNIFIED else a.max_time_s_object,
            "threads": a.threads, "device": a.device, "checkpoint": str(checkpoint),
            "resume": not a.force, "clouds": a.clouds,
        })
    return jobs


def run_jobs(jobs: list[dict[str, Any]], parallel: int, threads: int | None, log=print) -> list[dict[str, Any]]:
    results = []
    t0 = time.monotonic()
    if not jobs:
        return results

    def report(r: dict[str, Any]) -> None:
        results.append(r)
        if r["ok"]:
            log(f"[{r['name']}] done ({len(results)}/{len(jobs)}, {time.monotonic() - t0:.0f} s): val AUC "
                f"{_fmt(r['auc'])}, accuracy {_fmt(r['accuracy'])}, {r['epochs']} epochs in {_fmt(r['train_time_s'], 0)} s")
        else:
            log(f"[{r['name']}] FAILED ({len(results)}/{len(jobs)}): {r['error']}")

    if parallel <= 1:
        for job in jobs:
            try:
                report(train_one(job))
            except Exception as e:  # noqa: BLE001 - one failed model does not stop the others
                report({"name": job["name"], "ok": False, "error": f"{type(e).__name__}: {e}"})
        return results
    with ProcessPoolExecutor(max_workers=parallel, mp_context=get_context("spawn"), initializer=_worker_init,
                             initargs=(threads,)) as pool:
        futures = {pool.submit(train_one, job): job["name"] for job in jobs}
        log(f"training {', '.join(futures.values())}: {min(parallel, len(jobs))} at a time, "
            f"{threads or 'default'} torch thread(s) each")
        for f in as_completed(futures):
            try:
                report(f.result())
            except Exception as e:  # noqa: BLE001
                report({"name": futures[f], "ok": False, "error": f"{type(e).__name__}: {e}"})
    return results


def _fmt(x: Any, digits: int = 4) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


# ------------------------------------------------------------------------ command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rg lab train-all", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="folder of pair shards (e.g. data/reach)")
    p.add_argument("--out", required=True, help="models folder (e.g. services/planner/src/rg_planner/models)")
    p.add_argument("--models", nargs="+", default=list(ALL_MODELS), choices=ALL_MODELS,
                   help="which models (default: all: %(default)s)")
    p.add_argument("--max-time-s-unified", type=float, default=600.0, help="wall-time cap of the unified model")
    p.add_argument("--max-time-s-object", type=float, default=300.0, help="wall-time cap of each per-object model")
    p.add_argument("--parallel", type=int, default=2, help="models trained at once (processes)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per model")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    p.add_argument("--clouds", default=None, help="folder of <object>.npy clouds (default: the sim's sampler; "
                                                  "shipped models should use the default)")
    p.add_argument("--runs", default=str(DEFAULT_RUNS), help="checkpoint folder (default: %(default)s)")
    p.add_argument("--train-args", default="", help="options for train.py's settings, e.g. \"--epochs 50 --lr 3e-4\"")
    p.add_argument("--force", action="store_true", help="retrain models that exist, from scratch")
    p.add_argument("--init-from", default=None, metavar="DIR",
                   help="warm start each model from DIR/<name>.pt (e.g. a copy of the models shipped before; "
                        "the sidecar records the file's SHA-256); default: random initialisation")
    p.add_argument("--no-card", action="store_true", help="do not write MODEL_CARD.md")
    return p


ONNX_EXPORT_COMMAND = "uv run --with onnx --with onnxscript python -m rg_planner.learn.onnx_export"


def refresh_onnx(out: str | os.PathLike, names: list[str], exporter=None, log=print) -> list[str]:
    """Re-export ``NAME.onnx`` beside each retrained ``NAME.pt`` in ``out`` (the planner service's
    onnx runtime loads it: a stale export would score with the old weights). ``exporter``:
    ``(pt_path) -> (onnx_path, max difference)``, default ``rg_planner.learn.onnx_export.
    export_model``; without the ``export`` extra (onnx, onnxscript) nothing is written and the
    stale files are named with the command that re-exports them. Returns the names left stale."""
    out = Path(out)
    pts = [out / f"{n}.pt" for n in names if (out / f"{n}.pt").is_file()]
    if not pts:
        return []
    if exporter is None:
        try:
            import onnx  # noqa: F401
            import onnxscript  # noqa: F401
        except ImportError:
            stale = [p.stem for p in pts if p.with_suffix(".onnx").exists()]
            if stale:
                log(f"ONNX exports now stale (the export extra is not installed): {', '.join(stale)}; re-export with "
                    f"{ONNX_EXPORT_COMMAND} {' '.join(str(out / (n + '.pt')) for n in stale)}")
            return stale
        from rg_planner.learn.onnx_export import export_model as exporter
    stale = []
    for pt in pts:
        try:
            path, diff = exporter(pt)
            log(f"onnx: {path} (max |p_torch - p_onnx| = {diff:.2g})")
        except Exception as exc:  # noqa: BLE001 - reported, the .pt models stand
            stale.append(pt.stem)
            log(f"onnx export of {pt} failed: {exc}")
    return stale


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.parallel < 1 or (a.threads is not None and a.threads < 1):
        raise SystemExit("--parallel and --threads must be >= 1")
    Path(a.out).mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(a)
    results = run_jobs(jobs, a.parallel, a.threads)
    refresh_onnx(a.out, [r["name"] for r in results if r["ok"]])
    if not a.no_card:
        from rg_lab.train.card import write_card

        print(f"model card: {write_card(a.out)}", flush=True)
    failed = [r["name"] for r in results if not r["ok"]]
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
