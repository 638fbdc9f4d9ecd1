"""One batch-simulation episode without Zenoh (:func:`run_episode`), its spec, observation and
trajectory types, and the per-process worker state that ``batch`` (process pool) and
``ray_backend`` (Ray actors) share; usage and the policy protocol: :mod:`rg_lab.batch`."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose
from rg_sim.sim import GraspConfig, GraspResult, HandSim

DEFAULT_EPISODE_STEPS = 600
"""The authors' episode cap: 600 control steps (6 s)."""


@dataclass(frozen=True)
class EpisodeSpec:
    object_name: str
    pose: Pose
    seed: int = 0
    steps: int = DEFAULT_EPISODE_STEPS


@dataclass(frozen=True)
class Observation:
    step: int
    time_s: float
    """Simulated time since the end of the reset."""
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    targets: np.ndarray
    object_pos_m: np.ndarray
    object_quat_wxyz: np.ndarray
    roller_forces_n: np.ndarray
    """Normal force of each roller (A, B, C, D) on the object."""


Policy = Callable[[Observation], "np.ndarray | None"]
PolicyFactory = Callable[[EpisodeSpec], Policy]


@dataclass
class Trajectory:
    spec: EpisodeSpec
    grasp_ok: bool
    grasp_reason: str
    settled: Pose
    joint_positions: np.ndarray
    """(n + 1) x 12: after the reset, then after each control step."""
    targets: np.ndarray
    """n x 12: the targets applied at each control step."""
    object_pos_m: np.ndarray
    """(n + 1) x 3."""
    object_quat_wxyz: np.ndarray
    """(n + 1) x 4."""
    final_roller_forces_n: np.ndarray
    healthy: bool
    timestep_s: float
    wall_s: float

    @property
    def steps(self) -> int:
        return len(self.targets)


def run_episode(sim: HandSim, spec: EpisodeSpec, policy: Policy, grasp_config: GraspConfig | None = None,
                run_failed_grasp: bool = False) -> Trajectory:
    """One episode. When the reset could not grasp the object the policy is not run (zero steps:
    the episode is not a controller outcome) unless ``run_failed_grasp``."""
    t0 = time.perf_counter()
    res: GraspResult = sim.reset(spec.object_name, spec.pose, spec.seed, grasp_config)
    n = spec.steps if res.ok or run_failed_grasp else 0
    qs = np.empty((n + 1, hand.N_JOINTS))
    tg = np.empty((n, hand.N_JOINTS))
    ps = np.empty((n + 1, 3))
    qq = np.empty((n + 1, 4))
    d = sim.data
    qs[0] = sim.joint_positions()
    pose = sim.object_pose()
    ps[0], qq[0] = pose.position, pose.quat
    t_start = sim.time_s
    k = 0
    healthy = True
    forces = sim.roller_contacts()
    for k in range(n):
        obs = Observation(k, sim.time_s - t_start, qs[k], sim.joint_velocities(), sim.targets(), ps[k], qq[k], forces)
        target = policy(obs)
        if target is None:
            break
        sim.set_targets(target)
        tg[k] = sim.targets()
        sim.step(sim.substeps)
        qs[k + 1] = sim.joint_positions()
        oq = d.qpos[sim._oq:sim._oq + 7]
        ps[k + 1], qq[k + 1] = oq[:3], oq[3:] / np.linalg.norm(oq[3:])
        forces = sim.roller_contacts()
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            healthy = False
            k += 1
            break
    else:
        k = n
    return Trajectory(spec, res.ok, res.reason, res.pose, qs[:k + 1].copy(), tg[:k].copy(), ps[:k + 1].copy(),
                      qq[:k + 1].copy(), forces, healthy and sim.healthy(), sim.timestep_s, time.perf_counter() - t0)


# ------------------------------------------------------------------ worker state (one per process or Ray actor)
_WORKER: dict = {}


def _init_worker(timestep_s: float, control_period_s: float, policy_factory: PolicyFactory) -> None:
    _WORKER["sim"] = HandSim("cube", timestep_s=timestep_s, control_period_s=control_period_s)
    _WORKER["factory"] = policy_factory


def _run_one(spec: EpisodeSpec) -> Trajectory:
    return run_episode(_WORKER["sim"], spec, _WORKER["factory"](spec))


