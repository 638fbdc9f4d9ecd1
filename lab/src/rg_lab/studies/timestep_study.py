"""Choose the physics step: compare episode outcomes at the authors' 0.2 ms against larger steps.

    rg lab timestep-study [--episodes 200] [--steps-ms 0.2,0.5,1,2] [--processes 2]

The controller is not part of the sim, so each episode runs a deterministic scripted policy
(:class:`rg_lab.batch.ConstantRatePolicy`): after the reset (a training object at a seeded
random pose in the workspace and yaw), every roller and pivot turns at a constant velocity
drawn from the seed (rollers up to 1 rad/s, pivots up to 0.3 rad/s) for 2 s, bases and palm
holding. The same episodes run at every step. A "floor" row reruns the reference with every
initial position moved by 1 um: the changes that chaos alone causes.

Outcome class of an episode: ``grasp_failed``; ``dropped`` (the object left the workspace box
grown by 10 mm: a dropped object falls to the base plate, far outside); or ``held`` with the final pose
binned relative to the settled pose: displacement in 10 mm cells per axis and rotation angle in
45 degree bins. We keep the largest step whose classes all equal the 0.2 ms reference.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, quat_angle_between, quat_from_axis_angle
from rg_common.objects import TRAINING_OBJECTS

from rg_lab.batch import ConstantRateFactory, EpisodeSpec, Trajectory, run_episodes

FLOOR = -1.0
"""Key of the floor run (the reference step with shifted initial poses)."""

REFERENCE_STEP_S = 0.0002
CANDIDATE_STEPS_S = (0.0002, 0.0005, 0.001, 0.002)
EPISODE_S = 2.0
POSITION_SPREAD_M = (0.01, 0.01, 0.005)
YAW_SPREAD_RAD = math.radians(45)
DROP_MARGIN_M = 0.010
ROLLER_RATE_RAD_S = 1.0
PIVOT_RATE_RAD_S = 0.3
FLOOR_SHIFT_M = 1e-6
POSITION_BIN_M = 0.010
ANGLE_BIN_RAD = math.radians(45)


def episode_specs(n: int, seed: int = 0, control_period_s: float = 0.01) -> list[EpisodeSpec]:
    rng = np.random.default_rng(seed)
    steps = int(round(EPISODE_S / control_period_s))
    out = []
    for i in range(n):
        pos = rng.uniform(-1, 1, 3) * np.asarray(POSITION_SPREAD_M)
        q = quat_from_axis_angle([0, 0, 1], rng.uniform(-YAW_SPREAD_RAD, YAW_SPREAD_RAD))
        out.append(EpisodeSpec(TRAINING_OBJECTS[i % len(TRAINING_OBJECTS)], Pose.of(pos, q), seed=seed * 100_000 + i, steps=steps))
    return out


@dataclass(frozen=True)
class Outcome:
    cls: str
    final_pos_m: tuple[float, float, float]
    final_quat: tuple[float, float, float, float]


def outcome(t: Trajectory) -> Outcome:
    p, q = t.object_pos_m[-1], t.object_quat_wxyz[-1]
    if not t.grasp_ok:
        cls = "grasp_failed"
    elif not t.healthy:
        cls = "unstable"
    elif not hand.in_workspace(p, DROP_MARGIN_M):
        cls = "dropped"
    else:
        cell = np.floor((p - t.settled.position) / POSITION_BIN_M).astype(int)
        ang = int(quat_angle_between(t.settled.quat, q) // ANGLE_BIN_RAD)
        cls = f"held:{cell[0]},{cell[1]},{cell[2]}:{ang}"
    return Outcome(cls, tuple(float(x) for x in p), tuple(float(x) for x in q))  # type: ignore[arg-type]


CONTROLLER_EPISODE_STEPS = 600
CONTROLLER_MAX_ROT_RAD = math.radians(90)
CONTROLLER_MAX_SHIFT_M = 0.01


def controller_setup(specs: list[EpisodeSpec], seed: int):
    """``--policy controller``: the aim-and-roll controller (rg_controller, imported only here)
    toward a seeded goal per episode - a rotation of up to 90 degrees and a shift of up to
    1 cm from the start - for up to 600 control steps; the outcome class is the controller's
    own termination (reached / dropped / stuck / timeout)."""
    from rg_lab.eval.baseline import GoalTable

    from rg_common.geometry import quat_mul, random_quat

    rng = np.random.default_rng([seed, 1])
    goals = {}
    for s in specs:
        axis = random_quat(rng)[1:]
        dq = quat_from_axis_angle(axis, rng.uniform(0, CONTROLLER_MAX_ROT_RAD))
        shift = rng.uniform(-CONTROLLER_MAX_SHIFT_M, CONTROLLER_MAX_SHIFT_M, 3)
        goals[s.seed] = Pose.of(np.clip(s.pose.position + shift, -np.asarray(hand.WORKSPACE_HALF_EXTENT_M),
                                        np.asarray(hand.WORKSPACE_HALF_EXTENT_M)), quat_mul(dq, s.pose.quat))
    specs = [EpisodeSpec(s.object_name, s.pose, s.seed, CONTROLLER_EPISODE_STEPS + 1) for s in specs]
    return specs, GoalTable(goals), goals


def controller_outcome(t: Trajectory, goal: Pose) -> Outcome:
    from rg_controller.core import ControllerConfig, classify_sequence

    p, q = t.object_pos_m[-1], t.object_quat_wxyz[-1]
    if not t.grasp_ok:
        cls = "grasp_failed"
    elif not t.healthy:
        cls = "unstable"
    else:
        poses = [Pose.of(a, b) for a, b in zip(t.object_pos_m, t.object_quat_wxyz)]
        status, _ = classify_sequence(ControllerConfig(), poses, goal)
        cls = "timeout" if status.value == "running" else status.value
    return Outcome(cls, tuple(float(x) for x in p), tuple(float(x) for x in q))  # type: ignore[arg-type]


def _label(dt: float) -> str:
    return "floor (0.2 ms)" if dt == FLOOR else f"{1e3 * dt:g} ms"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="rg lab timestep-study", description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--steps-ms", default=",".join(f"{1e3 * s:g}" for s in CANDIDATE_STEPS_S))
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="write the per-episode outcomes here")
    ap.add_argument("--policy", choices=("scripted", "controller"), default="scripted",
                    help="scripted: constant roller/pivot rates (sim only); controller: the aim-and-roll controller "
                         "toward a goal, outcome = its termination class (default: %(default)s)")
    args = ap.parse_args(argv)
    steps = [float(x) * 1e-3 for x in args.steps_ms.split(",")]
    if REFERENCE_STEP_S not in steps:
        steps.insert(0, REFERENCE_STEP_S)
    specs = episode_specs(args.episodes, args.seed)
    shifted = [EpisodeSpec(s.object_name, Pose.of(s.pose.position + FLOOR_SHIFT_M, s.pose.quat), s.seed, s.steps) for s in specs]
    factory = ConstantRateFactory(ROLLER_RATE_RAD_S, PIVOT_RATE_RAD_S)
    classify = outcome
    if args.policy == "controller":
        specs, factory, goals = controller_setup(specs, args.seed)
        shifted = [EpisodeSpec(s.object_name, Pose.of(s.pose.position + FLOOR_SHIFT_M, s.pose.quat), s.seed, s.steps) for s in specs]

        def classify(t: Trajectory) -> Outcome:
            return controller_outcome(t, goals[t.spec.seed])
    results: dict[float, list[Outcome]] = {}
    walls = {}
    for dt in [*steps, FLOOR]:
        t0 = time.perf_counter()
        trajs = run_episodes(shifted if dt == FLOOR else specs, factory, processes=args.processes,
                             timestep_s=REFERENCE_STEP_S if dt == FLOOR else dt)
        walls[dt] = time.perf_counter() - t0
        results[dt] = [classify(t) for t in trajs]
        counts: dict[str, int] = {}
        for o in results[dt]:
            k = o.cls.split(":")[0]
            counts[k] = counts.get(k, 0) + 1
        print(f"{_label(dt)}: {walls[dt]:6.1f} s wall, classes {counts}", flush=True)
    ref = results[REFERENCE_STEP_S]
    print(f"\n{len(specs)} episodes, reference {1e3 * REFERENCE_STEP_S:g} ms")
    print(f"{'dt (ms)':>14} {'changed':>8} {'held<->dropped':>14} {'median |dp| mm':>15} {'p90 |dp| mm':>12} {'median dang deg':>16} {'wall s':>7}")
    chosen = REFERENCE_STEP_S
    summary = {}
    for dt in [*steps, FLOOR]:
        res = results[dt]
        changed = sum(a.cls != b.cls for a, b in zip(ref, res))
        flips = sum(a.cls.split(":")[0] != b.cls.split(":")[0] for a, b in zip(ref, res))
        both = [(a, b) for a, b in zip(ref, res) if a.cls.startswith("held") and b.cls.startswith("held")]
        dp = np.array([np.linalg.norm(np.subtract(a.final_pos_m, b.final_pos_m)) for a, b in both]) * 1e3
        da = np.degrees([quat_angle_between(a.final_quat, b.final_quat) for a, b in both])
        med_dp = float(np.median(dp)) if len(dp) else 0.0
        p90_dp = float(np.percentile(dp, 90)) if len(dp) else 0.0
        med_da = float(np.median(da)) if len(da) else 0.0
        print(f"{_label(dt):>14} {changed:8d} {flips:14d} {med_dp:15.3f} {p90_dp:12.3f} {med_da:16.3f} {walls[dt]:7.1f}")
        summary[dt] = {"changed": changed, "held_dropped_flips": flips, "median_dp_mm": med_dp, "p90_dp_mm": p90_dp,
                       "median_dangle_deg": med_da, "wall_s": walls[dt]}
        if dt != FLOOR and changed == 0 and dt > chosen:
            chosen = dt
    print(f"\nlargest step with no outcome class changed: {1e3 * chosen:g} ms")
    print(f"(floor: {summary[FLOOR]['changed']} of {len(specs)} classes change at {1e3 * REFERENCE_STEP_S:g} ms when the "
          f"initial positions move by {FLOOR_SHIFT_M * 1e6:g} um)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"episodes": len(specs), "summary": {_label(k): v for k, v in summary.items()},
                       "outcomes": {_label(k): [o.cls for o in v] for k, v in results.items()}}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
