"""Batch simulation without Zenoh, for data collection.

An episode: reset to (object, pose, seed) - place the object, close the hand, settle - then
call a control callback once per control period (100 Hz) for up to ``steps`` periods and
record the joint positions and the object pose after each period.

    from rg_lab.batch import EpisodeSpec, run_episodes
    trajs = run_episodes(specs, MyPolicyFactory(), processes=2)

``policy_factory(spec)`` makes one policy per episode (so it can be seeded by the spec); a
policy is called as ``policy(obs)`` with an :class:`Observation` and returns the 12 joint
targets (hand.JOINT_NAMES order), or ``None`` to end the episode. Both must be picklable
(module-level classes) when ``processes > 1``: each worker process keeps one HandSim.

The control callback closes the loop, so ``mujoco.rollout`` (open-loop controls) does not
apply; the physics substeps run in one ``mj_step(nstep=...)`` call and episodes are spread
over processes (or over a Ray cluster: ``ray_address``, see ``ray_backend``).
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rg_common import hand
from rg_sim.mjcf import CONTROL_PERIOD_S, DEFAULT_TIMESTEP_S

from .episode import (
    DEFAULT_EPISODE_STEPS,
    EpisodeSpec,
    Observation,
    Policy,
    PolicyFactory,
    Trajectory,
    _init_worker,
    _run_one,
    run_episode,
)

__all__ = [
    "DEFAULT_EPISODE_STEPS", "ConstantRateFactory", "ConstantRatePolicy", "EpisodeSpec", "HoldPolicy", "Observation",
    "Policy", "PolicyFactory", "Trajectory", "run_episode", "run_episodes",
]


def run_episodes(specs: Sequence[EpisodeSpec], policy_factory: PolicyFactory, processes: int = 1,
                 timestep_s: float = DEFAULT_TIMESTEP_S, control_period_s: float = CONTROL_PERIOD_S,
                 progress: Callable[[int, int], None] | None = None, ray_address: str | None = None) -> list[Trajectory]:
    """Run episodes (in order of ``specs``), in this process or spread over ``processes``; with
    ``ray_address``, over Ray actors instead (``ray_backend``; ``processes <= 0``: one per CPU)."""
    specs = list(specs)
    out: list[Trajectory] = []
    if ray_address is not None:
        from .ray_backend import run_episodes_ray

        if not specs:
            return out
        return run_episodes_ray(specs, policy_factory, processes, timestep_s, control_period_s, progress, ray_address)
    if processes <= 1:
        _init_worker(timestep_s, control_period_s, policy_factory)
        for i, s in enumerate(specs):
            out.append(_run_one(s))
            if progress:
                progress(i + 1, len(specs))
        return out
    # concurrent.futures, not multiprocessing.Pool: a worker that dies (its start-up failed, the
    # sim crashed) breaks the executor and raises here, where Pool silently starts a replacement
    # and waits forever for the lost task (issue 20: a datagen script without a __main__ guard
    # stalled with "workers restarting": each spawned worker re-ran the script and died)
    ctx = mp.get_context("spawn")
    try:
        with ProcessPoolExecutor(processes, mp_context=ctx, initializer=_init_worker,
                                 initargs=(timestep_s, control_period_s, policy_factory)) as pool:
            chunk = max(1, len(specs) // (8 * processes))
            for i, t in enumerate(pool.map(_run_one, specs, chunksize=chunk)):
                out.append(t)
                if progress:
                    progress(i + 1, len(specs))
    except BrokenProcessPool as exc:
        raise RuntimeError(
            f"a worker process of run_episodes died ({exc}). If this runs from a script, the script "
            "must start its work under `if __name__ == \"__main__\":` (worker processes are spawned and "
            "import the main module); otherwise the worker's start-up or the sim crashed (its stderr "
            "says why)") from exc
    return out


# ------------------------------------------------------------------ scripted policies
@dataclass(frozen=True)
class HoldPolicy:
    """Keep the targets the reset left (the grasp's holding targets)."""

    def __call__(self, obs: Observation) -> np.ndarray:
        return obs.targets


class ConstantRatePolicy:
    """Open loop: constant velocities for the rollers and pivots, bases and palm held.

    A deterministic stand-in for the controller: velocities are drawn once from the seed
    (rollers uniform in +-roller_rad_s, pivots in +-pivot_rad_s); targets ramp by velocity *
    control period per step (pivots clipped to their limits by the sim).
    """

    def __init__(self, seed: int, roller_rad_s: float = 3.0, pivot_rad_s: float = 1.0,
                 control_period_s: float = CONTROL_PERIOD_S):
        rng = np.random.default_rng(seed)
        v = np.zeros(hand.N_JOINTS)
        for f in hand.FINGERS:
            v[hand.JOINT_INDEX[f"{f.name}_roller"]] = rng.uniform(-roller_rad_s, roller_rad_s)
            v[hand.JOINT_INDEX[f"{f.name}_pivot"]] = rng.uniform(-pivot_rad_s, pivot_rad_s)
        self.increment = v * control_period_s

    def __call__(self, obs: Observation) -> np.ndarray:
        return obs.targets + self.increment


@dataclass(frozen=True)
class ConstantRateFactory:
    roller_rad_s: float = 3.0
    pivot_rad_s: float = 1.0

    def __call__(self, spec: EpisodeSpec) -> ConstantRatePolicy:
        return ConstantRatePolicy(spec.seed, self.roller_rad_s, self.pivot_rad_s)
