"""Collect reachability data: run the aim-and-roll controller in the simulator on sampled pose
pairs and write labelled Parquet shards (``dataset.py``).

    rg lab datagen --object cube --out data/reach --shards 40 \\
        --pairs-per-shard 256 [--rebalance 2] [--processes 2] [--seed 0] [--steps 600] [--ray auto]

    rg lab datagen --object cube --out data/reach_planner --distribution planner --shards 24 \
        --pairs-per-shard 256 --rebalance 1 [--edge-shares rotation=0.3,translation=0.1,...]

``--distribution planner`` draws the planner's own edges (:mod:`rg_lab.data.planner_edges`:
steps from grasp-feasible tree poses, goal connections, uniform pairs; every row's kind in the
shard's metadata) instead of uniform pairs; keep the two in separate folders. The ``selected``
kind (``--edge-shares selected=1 --selector both``) labels the edges of the paths the planner
finds with the shipped models (:mod:`rg_lab.data.selected_edges`), the second data round:

    rg lab datagen --object mug --out data/reach_planner --distribution planner --shards 6 \
        --edge-shares selected=1 --rebalance 0

Per object and shard index ``k`` (shards already on disk are skipped, so an interrupted run
resumes where it stopped and redraws nothing):

1. **sampled shard** ``k``: ``--pairs-per-shard`` pairs from :func:`sampling.sample_pairs` with the
   shard's own generator (:func:`sampling.shard_rng`), one simulated episode each;
2. **rebalanced shard** ``REBALANCED_SHARD_OFFSET + k`` (with ``--rebalance R > 0``): ``R`` noisy
   copies (3 mm / 10 deg on both poses) of every positive of sampled shard ``k``, run the same
   way; each row's ``parent_episode`` names its positive, which keeps them on the same side of the
   train / validation split.

An episode (``rg_lab.batch``): reset the sim to (object, start, seed) - place, close the hand,
settle - then run ``rg_controller.policy.AimAndRollPolicy`` toward the goal for up to
``--steps`` control steps (100 Hz). The row's ``start`` is the pose **as settled** (where the
controller actually started; the requested start is only the reset's target). Label 1 iff the
controller's own termination test says ``reached`` (e_p < 5 mm and eq. 5 e_q < 0.05) before
``dropped`` (slip: a jump of more than 6 mm or 11 deg within 5 control steps), ``stuck`` or
``timeout``; ``reason`` records which, ``slipped`` whether it was a drop. Episodes whose reset
could not grasp the object (or whose physics went non-finite) are not controller outcomes and
are left out; the shard's metadata counts them (``extra.grasp_failures``, ``extra.unhealthy``).

``rg_sim`` and ``rg_controller`` are imported only here, at run time: the planner package does
not depend on them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rg_lab.data.dataset import (
    SOURCE_REBALANCED,
    SOURCE_SAMPLED,
    PairTable,
    ShardMeta,
    completed_shards,
    episode_ids,
    file_sha256,
    read_shard,
    shard_name,
    write_shard,
)
from rg_lab.data.sampling import (
    REL_ROT_HAAR,
    REL_ROT_UNIFORM_ANGLE,
    REBALANCE_POS_NOISE_M,
    REBALANCE_ROT_NOISE_RAD,
    PairSamplingConfig,
    rebalance_pairs,
    sample_pairs,
    shard_rng,
)
from rg_lab.data.planner_edges import KINDS, SELECTORS, PlannerEdgeConfig, grasp_feasible_for, sample_planner_edges
from rg_lab.data.selected_edges import planner_query, selector_models
from rg_lab.data.symmetry import TRAINING_EXCLUDED

DISTRIBUTION_UNIFORM = "uniform"
DISTRIBUTION_PLANNER = "planner"
DISTRIBUTIONS = (DISTRIBUTION_UNIFORM, DISTRIBUTION_PLANNER)
REBALANCED_SHARD_OFFSET = 50_000
"""Rebalanced shard ``k`` has index ``REBALANCED_SHARD_OFFSET + k`` (sampled shards are below it)."""
DEFAULT_STEPS = 600
REACHED = "reached"
DROPPED = "dropped"


@dataclass(frozen=True)
class GoalFactory:
    """Policy factory for ``rg_lab.batch.run_episodes``: the episode's goal looked up by its seed
    (the episode id). Module level and plain data, so it pickles to worker processes."""

    goals: dict
    max_steps: int = DEFAULT_STEPS

    def __call__(self, spec):
        from rg_controller.core import ControllerConfig
        from rg_controller.policy import AimAndRollPolicy

        return AimAndRollPolicy(self.goals[spec.seed], ControllerConfig(max_steps=self.max_steps), object_name=spec.object_name)


@dataclass(frozen=True)
class Outcome:
    """What one episode says about its pair."""

    ok: bool
    """False: not a controller outcome (grasp failed, physics unhealthy); the row is dropped."""
    why_not: str
    start: np.ndarray
    """The settled start pose (7,)."""
    label: int
    reason: str
    steps: int
    pos_error_m: float
    orientation_error: float


Runner = Callable[[str, np.ndarray, np.ndarray, np.ndarray, int, int, Callable[[int], None]], list[Outcome]]
"""``(object, starts, goals, episode seeds, steps, processes, advance) -> outcomes``; ``advance(n)``
reports progress."""


def sim_runner(object_name: str, starts: np.ndarray, goals: np.ndarray, seeds: np.ndarray, steps: int,
               processes: int, advance: Callable[[int], None], ray_address: str | None = None) -> list[Outcome]:
    """Episodes in the simulator's batch API with the aim-and-roll controller (over a process
    pool, or over Ray actors when ``ray_address`` is given)."""
    from rg_common.geometry import Pose, pose_errors
    from rg_controller.core import ControllerConfig, classify_sequence
    from rg_lab.batch import EpisodeSpec, run_episodes

    goal_poses = {int(s): Pose.of(g[:3], g[3:]) for s, g in zip(seeds, goals)}
    # one more step than the budget: the policy sees the last pose and reports the termination
    specs = [EpisodeSpec(object_name, Pose.of(p[:3], p[3:]), seed=int(s), steps=steps + 1) for p, s in zip(starts, seeds)]
    done = [0]

    def progress(i: int, n: int) -> None:
        advance(i - done[0])
        done[0] = i

    trajs = run_episodes(specs, GoalFactory(goal_poses, steps), processes=processes, progress=progress,
                         ray_address=ray_address)
    cfg = ControllerConfig(max_steps=steps)
    out = []
    for tr in trajs:
        goal = goal_poses[tr.spec.seed]
        settled = np.concatenate([tr.settled.position, tr.settled.quat])
        if not tr.grasp_ok or not tr.healthy:
            out.append(Outcome(False, "grasp_failed" if not tr.grasp_ok else "unhealthy", settled, 0, "", 0, np.nan, np.nan))
            continue
        poses = [Pose.of(p, q) for p, q in zip(tr.object_pos_m, tr.object_quat_wxyz)]
        status, _ = classify_sequence(cfg, poses, goal)
        reason = "timeout" if status.value == "running" else status.value
        e_p, e_q = pose_errors(goal, poses[-1])
        out.append(Outcome(True, "", settled, int(reason == REACHED), reason, tr.steps, e_p, e_q))
    return out


def _geometry_digest(name: str) -> str:
    try:
        from rg_common.object_geometry import geometry_digest

        return geometry_digest(name)
    except KeyError:  # an object the geometry module does not know (a fake runner's)
        return "unknown"


def controller_version(config: Any = None) -> str:
    """The controller a label describes: the package version and the behaviour-defining fields
    of ``config`` (default: the installed defaults; options that are off and listed in
    ``rg_controller.core.config.VERSION_NEUTRAL_OFF`` are left out, so adding one does not make
    the data stale)."""
    try:
        from importlib.metadata import version

        from rg_controller.core import ControllerConfig
        from rg_controller.core.config import behaviour_fields

        cfg = behaviour_fields(config if config is not None else ControllerConfig())
        return f"rg-controller {version('rg-controller')} aim-and-roll " + json.dumps(cfg, sort_keys=True, default=str)
    except Exception as exc:  # noqa: BLE001 - recorded, not fatal for a fake runner
        return f"unknown ({type(exc).__name__})"


GRASP_FORCE_KEY = "grasp_finger_force_n"
"""``physics`` key of the reset's holding force per revolute finger (N); data from before it was
recorded were made with ``GRASP_FORCE_UNRECORDED_N``."""
GRASP_FORCE_UNRECORDED_N = 2.0


def physics_matches(recorded: dict[str, Any], now: dict[str, Any] | None = None) -> bool:
    """Whether labels simulated with ``recorded`` physics describe the installed sim (``now``):
    the same settings, a missing grasp force counting as the 2 N of the data made before it was
    recorded."""
    now = now if now is not None else sim_physics()
    full = {GRASP_FORCE_KEY: GRASP_FORCE_UNRECORDED_N, **recorded}
    return all(full.get(k) == v for k, v in now.items())


def sim_physics() -> dict[str, Any]:
    """The simulation settings a label depends on (recorded in every shard's metadata)."""
    try:
        from rg_sim.mjcf import CONTROL_PERIOD_S, DEFAULT_TIMESTEP_S
        from rg_sim.sim import GraspConfig

        return {"timestep_s": DEFAULT_TIMESTEP_S, "substeps": round(CONTROL_PERIOD_S / DEFAULT_TIMESTEP_S),
                "control_period_s": CONTROL_PERIOD_S, "engine": _mujoco_version(),
                GRASP_FORCE_KEY: GraspConfig().finger_force_n}
    except Exception as exc:  # noqa: BLE001
        return {"timestep_s": None, "substeps": None, "error": f"{type(exc).__name__}: {exc}"}


def _mujoco_version() -> str:
    try:
        import mujoco

        return f"mujoco {mujoco.__version__}"
    except Exception:  # noqa: BLE001
        return "mujoco unknown"


@dataclass(frozen=True)
class DatagenConfig:
    object_name: str
    shards: int
    pairs_per_shard: int = 256
    rebalance: int = 2
    """Noisy copies per positive (0: no rebalancing)."""
    seed: int = 0
    steps: int = DEFAULT_STEPS
    processes: int = 2
    sampling: PairSamplingConfig = field(default_factory=PairSamplingConfig)
    pos_noise_m: float = REBALANCE_POS_NOISE_M
    rot_noise_rad: float = REBALANCE_ROT_NOISE_RAD
    distribution: str = DISTRIBUTION_UNIFORM
    """``uniform``: :func:`sampling.sample_pairs` with ``sampling``; ``planner``: the planner's own
    edges, :func:`planner_edges.sample_planner_edges` with ``edges`` (feasible tree poses; rebalanced
    copies clipped to the planner's workspace box)."""
    edges: PlannerEdgeConfig = field(default_factory=PlannerEdgeConfig)

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {self.distribution!r}")
        if self.object_name in TRAINING_EXCLUDED:
            raise ValueError(f"{self.object_name!r} is the unseen test object: no training data for it")
        if self.shards < 0 or self.pairs_per_shard < 1 or self.rebalance < 0 or self.steps < 1:
            raise ValueError("shards >= 0, pairs_per_shard >= 1, rebalance >= 0 and steps >= 1 are required")
        if self.shards > REBALANCED_SHARD_OFFSET:
            raise ValueError(f"at most {REBALANCED_SHARD_OFFSET} sampled shards")


def _episode_seeds(cfg: DatagenConfig, shard_index: int, n: int) -> np.ndarray:
    """Per-episode seeds: the episode ids (unique, deterministic; the sim seeds its reset with it)."""
    return episode_ids(shard_index, n)


def outcome_table(object_name: str, outcomes: Sequence[Outcome], goals: np.ndarray, requested_starts: np.ndarray, *,
                  seeds: np.ndarray, episode_ids: np.ndarray, parent_episode: np.ndarray | None,
                  source: str | np.ndarray) -> PairTable:
    """The rows of the controller outcomes among ``outcomes`` (grasp failures left out); the
    per-episode arrays (``goals``, ``seeds``, ...) are in episode order, one entry per outcome."""
    keep = np.array([o.ok for o in outcomes], dtype=bool).reshape(-1)
    kept = [o for o in outcomes if o.ok]
    return PairTable.build(
        object_name,
        np.array([o.start for o in kept]).reshape(-1, 7),
        np.asarray(goals)[keep],
        np.array([o.label for o in kept], dtype=np.int8),
        seeds=np.asarray(seeds)[keep],
        episode_ids=np.asarray(episode_ids)[keep],
        parent_episode=None if parent_episode is None else np.asarray(parent_episode)[keep],
        source=source if isinstance(source, str) else np.asarray(source, dtype=object)[keep],
        steps=np.array([o.steps for o in kept], dtype=float),
        pos_error_m=np.array([o.pos_error_m for o in kept], dtype=float),
        orientation_error=np.array([o.orientation_error for o in kept], dtype=float),
        slipped=np.array([o.reason == DROPPED for o in kept], dtype=object),
        reason=np.array([o.reason for o in kept], dtype=object),
        requested_start=np.asarray(requested_starts)[keep],
    )


def _write(out: Path, cfg: DatagenConfig, shard_index: int, source: str, starts: np.ndarray, goals: np.ndarray,
           outcomes: Sequence[Outcome], parents: np.ndarray | None, physics: dict, ctl_version: str, wall_s: float,
           kinds: np.ndarray | None = None) -> Path:
    ids = episode_ids(shard_index, len(outcomes))
    keep = np.array([o.ok for o in outcomes], dtype=bool)
    table = outcome_table(cfg.object_name, outcomes, goals, starts, seeds=_episode_seeds(cfg, shard_index, len(outcomes)),
                          episode_ids=ids, parent_episode=parents, source=source)
    reasons = [o.why_not for o in outcomes if not o.ok]
    meta = ShardMeta(
        object=cfg.object_name, generator_seed=cfg.seed, controller_version=ctl_version, physics=physics,
        shard_index=shard_index,
        sampling={**asdict(cfg.sampling), "source": source, "pairs": len(outcomes), **_distribution_meta(cfg, kinds, keep),
                  "rebalance_pos_noise_m": cfg.pos_noise_m, "rebalance_rot_noise_rad": cfg.rot_noise_rad,
                  "episode_steps": cfg.steps},
        extra={"grasp_failures": reasons.count("grasp_failed"), "unhealthy": reasons.count("unhealthy"),
               "wall_s": round(wall_s, 2), "object_geometry": _geometry_digest(cfg.object_name)},
    )
    return write_shard(out, table, meta)


def _distribution_meta(cfg: DatagenConfig, kinds: np.ndarray | None, keep: np.ndarray) -> dict[str, Any]:
    """The shard's pair distribution; planner-edge shards also list each kept row's kind (in row
    order) and the kind counts of the kept rows."""
    if cfg.distribution == DISTRIBUTION_UNIFORM:
        return {"distribution": DISTRIBUTION_UNIFORM}
    meta: dict[str, Any] = {"distribution": DISTRIBUTION_PLANNER, "planner_edges": cfg.edges.to_dict()}
    if cfg.edges.selected > 0:
        meta["selector_models"] = selector_model_hashes(cfg.object_name, cfg.edges.selector)
    if kinds is not None:
        kept = [str(k) for k in np.asarray(kinds, dtype=object)[keep]]
        meta["kinds"] = kept
        meta["kind_counts"] = {k: kept.count(k) for k in KINDS}
    return meta


SELECTOR_SEED_STRIDE = 100_000
"""Planner seed of a shard's selector queries: shard index x stride + query index."""


def selector_model_hashes(object_name: str, selector: str) -> dict[str, str]:
    """SHA-256 of each shipped model whose plans give a shard's selected edges."""
    from rg_planner.learn.registry import model_path

    return {m: file_sha256(model_path(m)) for m in selector_models(object_name, selector)}


def draw_pairs(cfg: DatagenConfig, shard_index: int, feasible=None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The sampled shard's pairs ``(starts, goals, kinds)`` (kinds None for the uniform
    distribution), from the shard's own generator: the same shard always gets the same pairs."""
    rng = shard_rng(cfg.seed, cfg.object_name, shard_index)
    if cfg.distribution == DISTRIBUTION_UNIFORM:
        starts, goals = sample_pairs(rng, cfg.pairs_per_shard, cfg.sampling)
        return starts, goals, None
    feasible = feasible if feasible is not None else grasp_feasible_for(cfg.object_name)
    query = None
    if cfg.edges.selected > 0:  # the planner's own searches, with the shipped models (selected_edges)
        query = planner_query(cfg.object_name, cfg.edges.selector, cfg.edges.selector_timeout_s,
                              seed=shard_index * SELECTOR_SEED_STRIDE)
    return sample_planner_edges(rng, cfg.pairs_per_shard, feasible, cfg.edges, cfg.sampling, plan_query=query)


def generate(cfg: DatagenConfig, out: str | Path, runner: Runner = sim_runner, progress: bool = True,
             log: Callable[[str], None] = print, physics: dict | None = None, ctl_version: str | None = None,
             feasible=None) -> dict[str, Any]:
    """Write the missing shards of ``cfg`` into ``out``; returns counts of what was done.
    ``feasible`` (planner distribution only): the pose-row feasibility test, default
    ``grasp_feasibility`` on the object's shape."""
    from tqdm import tqdm

    out = Path(out)
    physics = physics if physics is not None else sim_physics()
    ctl_version = ctl_version if ctl_version is not None else controller_version()
    done = completed_shards(out, cfg.object_name)
    todo = [k for k in range(cfg.shards) if k not in done or (cfg.rebalance and REBALANCED_SHARD_OFFSET + k not in done)]
    counts = {"sampled_shards": 0, "rebalanced_shards": 0, "episodes": 0, "positives": 0, "skipped_shards": cfg.shards - len(todo)}
    if not todo:
        log(f"{cfg.object_name}: all {cfg.shards} shards present in {out}")
        return counts
    bar = tqdm(total=None, unit="ep", desc=cfg.object_name, disable=not progress, file=sys.stderr)
    try:
        for k in todo:
            if k not in done:
                starts, goals, kinds = draw_pairs(cfg, k, feasible)
                bar.set_postfix(shard=str(k))
                t0 = time.monotonic()
                outcomes = runner(cfg.object_name, starts, goals, _episode_seeds(cfg, k, len(starts)), cfg.steps,
                                  cfg.processes, bar.update)
                path = _write(out, cfg, k, SOURCE_SAMPLED, starts, goals, outcomes, None, physics, ctl_version,
                              time.monotonic() - t0, kinds)
                counts["sampled_shards"] += 1
                counts["episodes"] += len(outcomes)
                counts["positives"] += sum(o.label for o in outcomes if o.ok)
                log(f"{path.name}: {sum(o.ok for o in outcomes)} episodes, {sum(o.label for o in outcomes if o.ok)} reached")
            if not cfg.rebalance or REBALANCED_SHARD_OFFSET + k in done:
                continue
            table, _ = read_shard(out / shard_name(cfg.object_name, k))
            pos = np.flatnonzero(table.label == 1)
            rb = REBALANCED_SHARD_OFFSET + k
            rrng = shard_rng(cfg.seed, cfg.object_name, rb)
            if len(pos):
                box = (cfg.sampling if cfg.distribution == DISTRIBUTION_UNIFORM else
                       replace(cfg.sampling, pos_half_extent_m=tuple(cfg.edges.workspace_half_extent_m)))
                s2, g2, parent = rebalance_pairs(rrng, table.start[pos], table.goal[pos], cfg.rebalance,
                                                 cfg.pos_noise_m, cfg.rot_noise_rad, box)
            else:
                s2, g2, parent = np.zeros((0, 7)), np.zeros((0, 7)), np.zeros(0, dtype=np.int64)
            bar.set_postfix(shard=str(rb))
            t0 = time.monotonic()
            outcomes = runner(cfg.object_name, s2, g2, _episode_seeds(cfg, rb, len(s2)), cfg.steps, cfg.processes,
                              bar.update) if len(s2) else []
            path = _write(out, cfg, rb, SOURCE_REBALANCED, s2, g2, outcomes, table.episode_id[pos][parent],
                          physics, ctl_version, time.monotonic() - t0)
            counts["rebalanced_shards"] += 1
            counts["episodes"] += len(outcomes)
            counts["positives"] += sum(o.label for o in outcomes if o.ok)
            log(f"{path.name}: {sum(o.ok for o in outcomes)} episodes near {len(pos)} positives, "
                f"{sum(o.label for o in outcomes if o.ok)} reached")
    finally:
        bar.close()
    return counts


def parse_shares(text: str) -> dict[str, float]:
    """``"rotation=0.3,goal=0.2,..."`` -> ``{"rotation": 0.3, ...}``; kinds not named get 0."""
    out = {k: 0.0 for k in KINDS}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in KINDS:
            raise ValueError(f"--edge-shares: {item!r} is not KIND=SHARE with KIND one of {', '.join(KINDS)}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--edge-shares: {value!r} is not a number") from None
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab datagen", description=__doc__.split("\n\n")[0])
    p.add_argument("--object", required=True, help="a training object's name")
    p.add_argument("--out", required=True, help="dataset folder (shards are added; existing ones are kept)")
    p.add_argument("--shards", type=int, required=True, help="sampled shards to have in the folder")
    p.add_argument("--pairs-per-shard", type=int, default=256)
    p.add_argument("--rebalance", type=int, default=2, help="noisy copies per positive (0: none)")
    p.add_argument("--seed", type=int, default=0, help="generator seed (the same seed resumes the same run)")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="control-step budget per episode")
    p.add_argument("--processes", type=int, default=2,
                   help="worker processes (with --ray: actors, 0 = one per CPU of the cluster)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the episodes on Ray: 'auto' (the cluster this node joined with `ray start`), "
                        "'ray://HOST:10001', or 'local' (start Ray here); default: a local process pool")
    p.add_argument("--distribution", choices=DISTRIBUTIONS, default=DISTRIBUTION_UNIFORM,
                   help="pairs: 'uniform' (the facts sheet's sampling) or 'planner' (the RRT's own edges: steps "
                        "from feasible tree poses, goal connections, uniform pairs; see rg_lab.data.planner_edges); "
                        "default: %(default)s. Use a separate --out folder per distribution")
    p.add_argument("--edge-shares", metavar="KIND=SHARE,...", default=None,
                   help="planner distribution: shares of " + ", ".join(KINDS) + " summing to 1 (default: "
                        + ", ".join(f"{k}={v:g}" for k, v in PlannerEdgeConfig().shares().items()) + ")")
    p.add_argument("--selector", choices=SELECTORS, default=PlannerEdgeConfig.selector,
                   help="planner distribution, 'selected' share > 0: the shipped model(s) whose found paths give "
                        "the selected edges (rg_lab.data.selected_edges); default: %(default)s")
    p.add_argument("--max-rel-rot-deg", type=float, default=None,
                   help="uniform pairs: largest relative rotation (default: 180)")
    p.add_argument("--rel-rot", choices=(REL_ROT_UNIFORM_ANGLE, REL_ROT_HAAR), default=None,
                   help="uniform pairs: relative angle uniform (default) or independent uniform orientations")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    if a.processes < 0 or (a.processes == 0 and a.ray is None):
        p.error("--processes must be >= 1 (0 only with --ray)")
    try:
        sampling = PairSamplingConfig(**{k: v for k, v in (
            ("max_rel_rot_rad", None if a.max_rel_rot_deg is None else math.radians(a.max_rel_rot_deg)),
            ("rel_rot", a.rel_rot)) if v is not None})
        edges = PlannerEdgeConfig(**(parse_shares(a.edge_shares) if a.edge_shares else {}), selector=a.selector)
        if a.edge_shares and a.distribution != DISTRIBUTION_PLANNER:
            raise ValueError("--edge-shares needs --distribution planner")
        cfg = DatagenConfig(a.object, a.shards, a.pairs_per_shard, a.rebalance, a.seed, a.steps, a.processes,
                            sampling=sampling, distribution=a.distribution, edges=edges)
    except ValueError as e:
        p.error(str(e))
    runner = sim_runner if a.ray is None else partial(sim_runner, ray_address=a.ray)
    counts = generate(cfg, a.out, runner=runner, progress=not a.quiet)
    print(json.dumps(counts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
