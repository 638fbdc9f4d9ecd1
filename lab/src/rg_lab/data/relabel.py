"""Relabel a reachability dataset: the same pose pairs, simulated again with the installed
controller and physics.

    rg lab relabel data/reach_planner --out data/reach_planner_new [--objects mug,cube] [--processes 2]

A label describes the controller and the physics that produced it (the grasp included), so a
change to either makes every label stale. Drawing the pairs again would also redraw what the
pairs are (the selected edges depend on the models of their time, the rebalanced copies on the
old positives); relabelling keeps the pairs and asks only the question again: every row of
every shard of ``SRC`` is run once more from its requested start (``requested_start``, else
``start``), toward its goal, with its own episode seed and the shard's episode budget
(``sampling.episode_steps``). The new shard keeps the index, source, episode ids, parents,
sampling metadata and edge kinds of the old one, and records the installed controller version
and physics, and ``extra.relabelled_from`` (the old file's SHA-256, controller version,
physics and how many labels changed). Rows whose reset no longer grasps the object are left out
(``extra.grasp_failures``), like datagen's.

Sampled shards go first, rebalanced ones after them (a run stopped part-way holds whole
objects' sampled pairs); shards already in ``--out`` are skipped (resume after an
interruption). ``SRC`` is never written.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rg_lab.data.datagen import (
    DEFAULT_STEPS,
    REBALANCED_SHARD_OFFSET,
    Outcome,
    Runner,
    controller_version,
    outcome_table,
    sim_physics,
    sim_runner,
)
from rg_lab.data.dataset import file_sha256, read_shard, shard_paths, write_shard
from rg_lab.data.planner_edges import KINDS


def relabel_shard(path: Path, out: Path, runner: Runner, processes: int, physics: dict, ctl_version: str,
                  advance: Callable[[int], None] = lambda n: None) -> tuple[Path, dict[str, int]]:
    """Run the pairs of the shard at ``path`` again and write the relabelled shard into ``out``."""
    table, meta = read_shard(path)
    starts = table.requested_start if table.requested_start is not None else table.start
    steps = int(meta.sampling.get("episode_steps", DEFAULT_STEPS))
    t0 = time.monotonic()
    outcomes: list[Outcome] = runner(meta.object, starts, table.goal, table.seed, steps, processes, advance) if len(table) else []
    keep = np.array([o.ok for o in outcomes], dtype=bool).reshape(-1)
    new = outcome_table(meta.object, outcomes, table.goal, starts, seeds=table.seed, episode_ids=table.episode_id,
                        parent_episode=table.parent_episode, source=table.source)
    old_labels = table.label[keep]
    counts = {"rows": len(table), "kept": int(keep.sum()), "positives_before": int(table.label.sum()),
              "positives": int(new.label.sum()), "changed": int(np.sum(old_labels != new.label))}
    sampling = dict(meta.sampling)
    kinds = sampling.get("kinds")
    if kinds:
        sampling["kinds"] = [k for k, ok in zip(kinds, keep) if ok]
        sampling["kind_counts"] = {k: sampling["kinds"].count(k) for k in KINDS}  # as datagen counts them
    why_not = [o.why_not for o in outcomes if not o.ok]
    extra = {**meta.extra, "grasp_failures": why_not.count("grasp_failed"), "unhealthy": why_not.count("unhealthy"),
             "wall_s": round(time.monotonic() - t0, 2),
             "relabelled_from": {"file": path.name, "sha256": file_sha256(path), "controller_version": meta.controller_version,
                                 "physics": meta.physics, "rows": counts["rows"], "labels_changed": counts["changed"],
                                 "positives_before": counts["positives_before"]}}
    new_meta = replace(meta, controller_version=ctl_version, physics=physics, code_version="", created_utc="",
                       sampling=sampling, extra=extra)
    return write_shard(out, new, new_meta), counts


def _is_rebalanced(path: Path) -> bool:
    return int(path.name.removesuffix(".parquet").rsplit("-", 1)[1]) >= REBALANCED_SHARD_OFFSET


def relabel(src: str | Path, out: str | Path, objects: Iterable[str] | None = None, runner: Runner = sim_runner,
            processes: int = 2, progress: bool = True, log: Callable[[str], None] = print,
            physics: dict | None = None, ctl_version: str | None = None) -> dict[str, Any]:
    """Relabel every shard of ``src`` (optionally only ``objects``) missing from ``out``."""
    from tqdm import tqdm

    src, out = Path(src), Path(out)
    if src.resolve() == out.resolve():
        raise ValueError("--out must be another folder than the source (the source is kept as it is)")
    physics = physics if physics is not None else sim_physics()
    ctl_version = ctl_version if ctl_version is not None else controller_version()
    paths = shard_paths(src, objects)
    # sampled shards first, then the rebalanced ones (a run stopped part-way has whole objects' pairs)
    todo = sorted((p for p in paths if not (out / p.name).exists()), key=lambda p: (_is_rebalanced(p), p.name))
    total = {"shards": 0, "skipped_shards": len(paths) - len(todo), "rows": 0, "kept": 0, "positives_before": 0,
             "positives": 0, "changed": 0}
    rows = sum(len(read_shard(p)[0]) for p in todo)
    bar = tqdm(total=rows, unit="ep", desc="relabel", disable=not progress, file=sys.stderr)
    try:
        for p in todo:
            bar.set_postfix(shard=p.name)
            written, c = relabel_shard(p, out, runner, processes, physics, ctl_version, bar.update)
            total["shards"] += 1
            for k in c:
                total[k] += c[k]
            log(f"{written.name}: {c['kept']} of {c['rows']} rows kept, {c['positives_before']} -> {c['positives']} "
                f"reached, {c['changed']} labels changed")
    finally:
        bar.close()
    return total


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab relabel", description=__doc__.split("\n\n")[0])
    p.add_argument("src", help="dataset folder whose pairs are run again (not written)")
    p.add_argument("--out", required=True, help="folder for the relabelled shards (existing ones are skipped)")
    p.add_argument("--objects", default=None, help="comma-separated objects (default: every shard)")
    p.add_argument("--processes", type=int, default=2, help="worker processes")
    a = p.parse_args(argv)
    if a.processes < 1:
        p.error("--processes must be >= 1")
    objects = [o.strip() for o in a.objects.split(",")] if a.objects else None
    try:
        total = relabel(a.src, a.out, objects, processes=a.processes)
    except (ValueError, OSError) as exc:
        p.error(str(exc))
    print(f"{total['shards']} shards relabelled ({total['skipped_shards']} already there): {total['kept']} of "
          f"{total['rows']} rows kept, reached {total['positives_before']} -> {total['positives']}, "
          f"{total['changed']} labels changed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
