"""Speed of the simulator: physics steps/s, batch episodes/s, and the service's real-time factor.

    uv run python benchmarks/bench_sim.py [--episodes 20] [--processes 1,2] [--timestep 0.001]

* steps/s: a grasped cube held still, ``mj_step`` in chunks of one control period (contacts active)
  and one step per call.
* episodes/s: the batch API (rg_lab.batch.run_episodes), one episode = reset (place, grasp,
  0.55 s settle) + 600 control steps (6 s) of the open-loop constant-rate policy.
* real-time factor: simulated seconds per wall second of the service's loop body (step one
  200 Hz chunk, read the state, build and encode RollerState and two ObjectPose messages), run
  as fast as possible; the service itself runs at factor 1 unless given --rate-factor.
"""

from __future__ import annotations

import argparse
import platform
import time

import mujoco
import numpy as np

from rg_common import codec
from rg_common.geometry import Pose
from rg_common.messages import ObjectPose
from rg_common.objects import TRAINING_OBJECTS
from rg_sim.app import SimService, SimServiceConfig
from rg_lab.batch import ConstantRateFactory, EpisodeSpec, run_episodes
from rg_sim.mjcf import DEFAULT_TIMESTEP_S
from rg_sim.sim import HandSim


def bench_steps(timestep_s: float, seconds: float = 3.0) -> tuple[float, float]:
    sim = HandSim("cube", timestep_s=timestep_s)
    sim.reset("cube", Pose.identity(), seed=0)
    m, d = sim.model, sim.data
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        mujoco.mj_step(m, d, nstep=sim.substeps)
        n += sim.substeps
    chunked = n / (time.perf_counter() - t0)
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds / 2:
        for _ in range(100):
            mujoco.mj_step(m, d)
        n += 100
    single = n / (time.perf_counter() - t0)
    return chunked, single


def bench_episodes(n: int, processes: int, timestep_s: float) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    specs = [EpisodeSpec(TRAINING_OBJECTS[i % len(TRAINING_OBJECTS)], Pose.of(rng.uniform(-0.005, 0.005, 3), [1, 0, 0, 0]), i, 600)
             for i in range(n)]
    t0 = time.perf_counter()
    trajs = run_episodes(specs, ConstantRateFactory(1.0, 0.3), processes=processes, timestep_s=timestep_s)
    wall = time.perf_counter() - t0
    steps = sum(t.steps for t in trajs)
    return n / wall, steps / wall


def bench_rtf(timestep_s: float, seconds: float = 3.0) -> float:
    svc = SimService(SimServiceConfig(timestep_s=timestep_s))
    t0 = time.perf_counter()
    sim_t0 = svc.clock_s
    while time.perf_counter() - t0 < seconds:
        state, truth = svc.advance()
        codec.encode(state)
        codec.encode(truth)
        codec.encode(ObjectPose(truth.stamp_s, truth.pose, "sim"))
    return (svc.clock_s - sim_t0) / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--processes", default="1,2")
    ap.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP_S)
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, mujoco {mujoco.__version__}, timestep {args.timestep * 1e3:g} ms")
    chunked, single = bench_steps(args.timestep)
    print(f"physics steps/s (grasped cube): {chunked:,.0f} in control-period chunks, {single:,.0f} one step per call")
    for p in (int(x) for x in args.processes.split(",")):
        eps, ctl = bench_episodes(args.episodes, p, args.timestep)
        print(f"batch API, {p} process(es): {eps:.2f} episodes/s (600 control steps each), {ctl:,.0f} control steps/s, "
              f"{ctl * 0.01:.0f}x real time")
    print(f"service loop real-time factor (as fast as possible): {bench_rtf(args.timestep):.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
