"""The tags + IMU tracker closed-loop in simulation, in one process and on simulated time.

One episode: the sim grasps the object at ``start``; every control period (10 ms) the IMU
model samples the object's true motion, the camera exposes at ``camera_rate_hz`` (the tag
renderer draws the scene, JPEG-encodes it), each reaches the tracker after its latency
(``camera_latency_s``, the IMU's own) in arrival order, and the controller (aim and roll,
condition 3: straight to the goal) steps on the tracker's fused pose, or on the true pose
(``source="truth"``) for the comparison. While the tracker flags its pose stale the
controller holds, as the controller service does. ``dropouts`` blank the camera (no tag
seen) for the given intervals of episode time.

Recorded: the tracking error at each control step (fused pose vs the true pose at the fused
pose's stamp, and vs the true pose now: the second includes the IMU's latency), tags per
frame, stale time, and success judged on the true final pose (5 mm, 0.05).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from rg_common.camera import load_setup
from rg_common.geometry import Pose, pose_errors, quat_angle_between
from rg_common.tags import object_tags
from rg_controller.core import ControllerConfig
from rg_controller.policy import AimAndRollPolicy
from rg_sim.camera import RenderConfig, TagRenderer, scene_of
from rg_sim.imu import ImuConfig, SimImu
from rg_sim.sim import HandSim
from rg_tracker.core.fusion import FusionConfig
from rg_tracker.core.pipeline import TagImuTracker

EPOCH_S = 1_800_000_000.0
"""Stamps are this plus the sim's time (epoch-like values, as on the wire)."""


@dataclass(frozen=True)
class TrackingSetup:
    camera_rate_hz: float = 30.0
    camera_latency_s: float = 0.045
    """Exposure to delivery (RealSense colour stream over USB: ~ 1.5 frames)."""
    imu: ImuConfig = ImuConfig()
    render: RenderConfig = RenderConfig()
    fusion: FusionConfig | None = None
    dropouts: tuple[tuple[float, float], ...] = ()
    max_steps: int = 600


@dataclass
class EpisodeResult:
    source: str
    success: bool
    """On the true final pose: e_p < 5 mm and e_q < 0.05."""
    termination: str
    steps: int
    final_pos_err_m: float
    final_e_q: float
    pos_err_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Fused vs true at the fused pose's stamp, per control step (tracker source)."""
    rot_err_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pos_err_now_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rot_err_now_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stale: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    tags_per_frame: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    frames: int = 0


def run_episode(obj: str, start: Pose, goal: Pose, seed: int, source: str = "tracker",
                setup: TrackingSetup = TrackingSetup(), sim: HandSim | None = None,
                controller: ControllerConfig = ControllerConfig()) -> EpisodeResult:
    sim = sim or HandSim(obj)
    res = sim.reset(obj, start, seed)
    rng = np.random.default_rng([seed, 15])
    cam = load_setup()
    tags = object_tags(obj)
    renderer = TagRenderer(obj, cam, setup.render)
    imu = SimImu(setup.imu, tags.imu_pose.quat, rng)
    tracker = TagImuTracker(tags, cam, setup.fusion)
    policy = AimAndRollPolicy(goal, controller)
    period = sim.control_period_s
    t0 = sim.time_s
    events: list[tuple[float, int, str, object]] = []  # (arrival, seq, kind, payload)
    seq = 0
    next_exposure = t0
    truth: dict[int, Pose] = {}
    out = EpisodeResult(source, False, "running", 0, math.nan, math.nan)
    pe, re_, pn, rn, st = [], [], [], [], []
    targets = sim.targets()
    for k in range(setup.max_steps + 400):
        t = sim.time_s
        stamp = EPOCH_S + t
        true = sim.object_pose()
        truth[int(round(t / period))] = true
        if source == "tracker":
            r = imu.sample(stamp, true.quat)
            if r is not None:
                heapq.heappush(events, (r.arrival_s, seq, "imu", (r.stamp_s, r.gyro_rad_s)))
                seq += 1
            if t >= next_exposure - 1e-9:
                next_exposure += 1.0 / setup.camera_rate_hz
                rel = t - t0
                blind = any(a <= rel < b for a, b in setup.dropouts)
                scene = scene_of(sim)
                if blind:  # the object out of view: a frame without it
                    scene = SimpleNamespace(object_pose=Pose.of((0.0, 0.0, 5.0), (1.0, 0.0, 0.0, 0.0)), spheres=scene.spheres,
                                            capsules=scene.capsules)
                jpg = renderer.jpeg(scene, rng)
                heapq.heappush(events, (stamp + setup.camera_latency_s, seq, "img", (stamp, jpg)))
                seq += 1
                out.frames += 1
            while events and events[0][0] <= stamp + 1e-9:
                _, _, kind, (ts, payload) = heapq.heappop(events)
                if kind == "imu":
                    why = tracker.on_imu(ts, payload)
                else:
                    fr = tracker.on_image(ts, payload)
                    out.tags_per_frame.append(len(fr.tag_pose.used_ids) if fr.tag_pose else 0)
                    why = fr.problem
                if why:
                    out.problems.append(why)
            est = tracker.output()
            if est is None:
                pose, stale = None, True
            else:
                pose, stale = est.pose, est.stale
                ref = truth.get(int(round((est.stamp_s - EPOCH_S) / period)))
                if ref is not None:
                    pe.append(float(np.linalg.norm(pose.position - ref.position)))
                    re_.append(quat_angle_between(pose.quat, ref.quat))
                pn.append(float(np.linalg.norm(pose.position - true.position)))
                rn.append(quat_angle_between(pose.quat, true.quat))
                st.append(stale)
        else:
            pose, stale = true, False
        if policy.termination.done or k >= setup.max_steps + 399:
            break
        if pose is not None and not stale:
            obs = SimpleNamespace(joint_positions=sim.joint_positions(), targets=targets, object_pos_m=pose.pos_m,
                                  object_quat_wxyz=pose.quat_wxyz, roller_forces_n=sim.roller_contacts())
            nxt = policy(obs)
            if nxt is not None:
                targets = np.asarray(nxt)
                sim.set_targets(targets)
            if policy.steps >= setup.max_steps:
                break
        sim.step_control()
    final = sim.object_pose()
    e_p, e_q = pose_errors(goal, final)
    out.success = bool(res.ok and e_p < controller.reach_pos_tol_m and e_q < controller.reach_ori_tol)
    term = policy.termination.value
    if not policy.termination.done:
        term = "timeout"  # the episode's 600 control steps (or its wall of held steps) ran out
    out.termination = term if res.ok else "grasp failed"
    out.steps = policy.steps
    out.final_pos_err_m, out.final_e_q = e_p, e_q
    out.pos_err_m, out.rot_err_rad = np.asarray(pe), np.asarray(re_)
    out.pos_err_now_m, out.rot_err_now_rad = np.asarray(pn), np.asarray(rn)
    out.stale = np.asarray(st, dtype=bool)
    return out
