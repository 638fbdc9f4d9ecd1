"""The evaluation protocol shared by ``rg eval`` and ``rg lab baseline`` (issue 13, item 3).

* **Feasible starts and goals** (:func:`draw_feasible_pairs`): poses uniform in the workspace
  box, orientations uniform in SO(3) (as the paper); a pair is kept when both poses pass the
  one grasp-feasibility test (:func:`rg_common.feasibility.grasp_feasibility`) and the sim's
  grasp holds the object at both (the start is where the trial begins; a goal the hand cannot
  hold is not a goal).
* **Randomisation that changes the physics** (:class:`Randomisation`, drawn per trial as a
  :class:`Perturbation`): the roller-object friction of the pair (the object's geoms get the
  higher MuJoCo priority, so the pair uses the object's scaled friction), the object's mass
  and inertia, the pivots' initial angles and the rollers' (the reset's seed), and the tracked
  pose the controller sees: delayed by the tracker's latency and noisy
  (:class:`TrackedPoseModel`). Success and errors are always judged on the true pose.
* **Two readings of one trial** (:class:`FinalErrorPolicy`): success is the controller's own
  run (its step budget and termination, what ``srv/manipulate`` would answer) judged on the
  truth at 5 mm and eq. 5 < 0.05; the *final errors* of Fig. 6 are read where the run ends by
  itself (reached, stuck, dropped): a run the budget cut short goes on until no progress, with a
  generous cap (:class:`FinalApproach`).

The defaults are sized from the tracker's measured errors (``benchmarks/results/bench_tracker.json``:
median 0.31 mm / 0.13 deg against the truth at exposure time, exposure-to-pose latency median
57 ms): per-axis noise 0.3 mm and 0.3 deg (median norm about 0.46 mm / 0.46 deg, above the
tracker's, on purpose) and 60 ms of latency.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from rg_common import hand
from rg_common.contact_geometry import object_shape
from rg_common.feasibility import grasp_feasibility
from rg_common.geometry import Pose, pose_errors, quat_from_rotvec, quat_mul, random_quat


@dataclass(frozen=True)
class Randomisation:
    friction_range: tuple[float, float] = (0.8, 1.2)
    """Roller-object friction scale, uniform in this range."""
    mass_range: tuple[float, float] = (0.8, 1.2)
    """Object mass (and inertia) scale, uniform in this range (the issue's +-20 %)."""
    pivot_noise_rad: float = math.radians(3.0)
    """Standard deviation of the pivots' initial angles."""
    tracking_pos_noise_m: float = 0.0003
    """Per-axis standard deviation of the tracked position's white noise."""
    tracking_rot_noise_rad: float = math.radians(0.3)
    """Per-axis standard deviation of the tracked orientation's noise (a rotation vector)."""
    tracking_latency_s: float = 0.06
    """Age of the tracked pose the controller gets."""

    def __post_init__(self) -> None:
        for name in ("friction_range", "mass_range"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi and math.isfinite(hi)):
                raise ValueError(f"{name} must be 0 < low <= high, got {(lo, hi)}")
            object.__setattr__(self, name, (float(lo), float(hi)))
        for name in ("pivot_noise_rad", "tracking_pos_noise_m", "tracking_rot_noise_rad", "tracking_latency_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")

    def draw(self, seed: int) -> "Perturbation":
        rng = np.random.default_rng([seed, 13])
        return Perturbation(friction_scale=float(rng.uniform(*self.friction_range)),
                            mass_scale=float(rng.uniform(*self.mass_range)), seed=int(seed))

    @property
    def tracked(self) -> bool:
        """The controller sees a noisy or late pose (it then stops inside the tolerance:
        ``TRACKED_REACH_MARGIN``)."""
        return self.tracking_pos_noise_m > 0 or self.tracking_rot_noise_rad > 0 or self.tracking_latency_s > 0

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "Randomisation":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


TRACKED_REACH_MARGIN = 0.1
"""``ControllerConfig.reach_margin`` when the controller sees the tracked pose (as
``rg up`` gives the controller with a tracker): it stops at 4.5 mm / 0.045 so that the true
pose is inside 5 mm / 0.05 too. A ``--set reach_margin=...`` override wins."""

NOMINAL = Randomisation((1.0, 1.0), (1.0, 1.0), 0.0, 0.0, 0.0, 0.0)
"""No randomisation: the nominal physics and the true pose, as the earlier evaluations ran."""


@dataclass(frozen=True)
class Perturbation:
    """One trial's draw: the physics scales and the seed of everything else (the reset's roller
    and pivot angles, the tracking noise)."""

    friction_scale: float = 1.0
    mass_scale: float = 1.0
    seed: int = 0


# ------------------------------------------------------------------ physics
def apply_friction_scale(sim, scale: float):
    """Scale the roller-object friction of the pair; returns a function that undoes it.

    MuJoCo takes the larger friction of two geoms of equal priority, and the rollers' is 1.0, so
    scaling only the object's geoms changed nothing below 1 (issue 13: 34 of 46 repeats with a
    scale <= 1 equal to repeat 0 within 1 um). The object's geoms get a higher priority, so the
    pair uses the object's (scaled) friction; all geoms share solref, solimp and condim, so at
    scale 1 the physics is unchanged."""
    geoms = list(sim.object_geoms)
    friction = sim.model.geom_friction[geoms].copy()
    priority = sim.model.geom_priority[geoms].copy()
    sim.model.geom_friction[geoms] = friction * scale
    sim.model.geom_priority[geoms] = priority + 1

    def restore() -> None:
        sim.model.geom_friction[geoms] = friction
        sim.model.geom_priority[geoms] = priority

    return restore


def apply_mass_scale(sim, scale: float):
    """Scale the object's mass and inertia (the density changes, the shape does not); returns a
    function that undoes it."""
    b = sim.object_body
    mass, inertia = float(sim.model.body_mass[b]), sim.model.body_inertia[b].copy()
    sim.model.body_mass[b] = mass * scale
    sim.model.body_inertia[b] = inertia * scale

    def restore() -> None:
        sim.model.body_mass[b] = mass
        sim.model.body_inertia[b] = inertia

    return restore


def apply_physics(sim, p: Perturbation):
    """Apply ``p``'s friction and mass scales to the loaded object; returns the undo function."""
    undo = [apply_friction_scale(sim, p.friction_scale), apply_mass_scale(sim, p.mass_scale)]

    def restore() -> None:
        for u in reversed(undo):
            u()

    return restore


# ------------------------------------------------------------------ the tracked pose
class TrackedPoseModel:
    """What a tracker delivers: the true pose ``latency_steps`` control periods old (the oldest
    seen while fewer are known), with white Gaussian noise on the position and the orientation."""

    def __init__(self, latency_steps: int, pos_noise_m: float, rot_noise_rad: float, rng: np.random.Generator):
        if latency_steps < 0:
            raise ValueError("latency_steps must be >= 0")
        self.latency_steps, self.pos_noise_m, self.rot_noise_rad, self.rng = latency_steps, pos_noise_m, rot_noise_rad, rng
        self._history: deque = deque(maxlen=latency_steps + 1)

    @classmethod
    def of(cls, r: Randomisation, control_period_s: float, seed: int) -> "TrackedPoseModel":
        return cls(int(round(r.tracking_latency_s / control_period_s)), r.tracking_pos_noise_m, r.tracking_rot_noise_rad,
                   np.random.default_rng([seed, 29]))

    def __call__(self, obs):
        self._history.append((np.asarray(obs.object_pos_m, float), np.asarray(obs.object_quat_wxyz, float)))
        pos, quat = self._history[0]
        if self.pos_noise_m > 0:
            pos = pos + self.rng.normal(0.0, self.pos_noise_m, 3)
        if self.rot_noise_rad > 0:
            quat = quat_mul(quat_from_rotvec(self.rng.normal(0.0, self.rot_noise_rad, 3)), quat)
        return replace(obs, object_pos_m=pos, object_quat_wxyz=quat)


# ------------------------------------------------------------------ the trial's two readings
@dataclass(frozen=True)
class FinalApproach:
    """How the final errors are read (the paper's Fig. 6): a run the step budget cut short
    (TIMEOUT) goes on towards the goal until it ends by itself (reached, stuck: no progress,
    dropped) or ``cap_steps`` more steps; a run that ended by itself is not continued."""

    enabled: bool = True
    cap_steps: int = 2400
    """Generous: with the 600-step budget, 3000 steps (30 s) in all."""

    def config(self, base):
        return replace(base, max_steps=self.cap_steps)


def protocol_flags(settings: dict) -> list[str]:
    """The options of ``rg eval`` and ``rg lab baseline`` that give a results folder's recorded
    protocol and controller overrides (``settings.json``'s ``controller_overrides``,
    ``randomisation``, ``final_approach``), for the command line it records."""
    flags = [f"--set {k}={v}" for k, v in (settings.get("controller_overrides") or {}).items()]
    if settings["randomisation"] == NOMINAL.to_dict():
        flags.append("--nominal")
    if not settings["final_approach"]["enabled"]:
        flags.append("--no-final-approach")
    return flags


@dataclass
class ContactLossCount:
    """How often each roller read out of contact (sampled normal force below
    ``rg_controller.policy.CONTACT_FORCE_MIN_N``, what the controller's loss flags use) in the
    controller's own run, over the whole run and over its first ``early_steps`` control steps.
    In the condition-3 tuning trials the early share separates the outcomes (seed 1, mean over
    the four rollers: open cube and mug 0.13 in successes, 0.27 in failures, 0.37 in drops;
    docs/manipulation.md round 7)."""

    early_steps: int = 100
    steps: int = 0
    lost: np.ndarray = field(default_factory=lambda: np.zeros(len(hand.FINGERS)))
    lost_early: np.ndarray = field(default_factory=lambda: np.zeros(len(hand.FINGERS)))

    def add(self, lost) -> None:
        """One control step's loss flags (A-D, ``rg_controller.policy.contact_lost_flags``); None
        (no force reading) is not counted."""
        if lost is None:
            return
        out = np.asarray(lost, dtype=bool)
        if out.shape != self.lost.shape:
            raise ValueError(f"loss flags must have shape {self.lost.shape}, got {out.shape}")
        self.lost += out
        if self.steps < self.early_steps:
            self.lost_early += out
        self.steps += 1

    def share(self) -> list[float]:
        return (self.lost / max(1, self.steps)).round(4).tolist()

    def share_early(self) -> list[float]:
        return (self.lost_early / max(1, min(self.steps, self.early_steps))).round(4).tolist()


class FinalErrorPolicy:
    """Batch policy: ``run`` (the controller's own execution, e.g. a ``WaypointPolicy``) fed the
    tracked pose; when it ends, the true errors to ``goal`` are kept as the trial's outcome (its
    success); then, when the budget cut it short and ``approach.enabled``, an aim-and-roll
    episode to the goal goes on until no progress (``FinalApproach``); the episode's last pose
    gives the final errors."""

    def __init__(self, run, goal: Pose, config, object_name: str | None, tracked: TrackedPoseModel | None,
                 approach: FinalApproach = FinalApproach()):
        self.run, self.goal, self.config, self.object_name = run, goal, config, object_name
        self.tracked, self.approach = tracked, approach
        self.outcome_errors: tuple[float, float] | None = None
        self.approach_steps = 0
        self.approach_termination: str | None = None
        self._second = None
        self.contacts = ContactLossCount()
        """Roller contact losses during the controller's run (not the final approach)."""

    def __call__(self, obs):
        seen = self.tracked(obs) if self.tracked is not None else obs
        if self.outcome_errors is None:
            target = self.run(seen)
            if target is not None:
                from rg_controller.policy import contact_lost_flags

                self.contacts.add(contact_lost_flags(obs))
                return target
            truth = Pose(tuple(obs.object_pos_m), tuple(obs.object_quat_wxyz))
            self.outcome_errors = pose_errors(self.goal, truth)
            if not self.approach.enabled or self.run.termination.value != "timeout":
                return None
            from rg_controller.policy import AimAndRollPolicy

            self._second = AimAndRollPolicy(self.goal, self.approach.config(self.config), object_name=self.object_name)
        if self._second is None:
            return None
        target = self._second(seen)
        if target is None:
            self.approach_termination = self._second.termination.value
        else:
            self.approach_steps += 1
        return target


# ------------------------------------------------------------------ feasible pairs
def random_pose(rng: np.random.Generator) -> Pose:
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(rng.uniform(-half, half), random_quat(rng))


def feasible(sim, obj: str, pose: Pose, shape=None) -> tuple[bool, str]:
    """The pure feasibility test, then the sim's grasp (it also settles the pose)."""
    f = grasp_feasibility(shape if shape is not None else object_shape(obj), pose)
    if not f.ok:
        return False, f.reason
    g = sim.reset(obj, pose, seed=0)
    return g.ok, g.reason


def draw_feasible_pairs(obj: str, count: int, rng: np.random.Generator, sim=None,
                        max_draws: int = 400) -> tuple[list[tuple[Pose, Pose]], dict]:
    """``count`` (start, goal) pairs, each pose feasible (:func:`feasible`); returns them and
    the draw statistics (poses drawn, rejected by the pure test, by the sim's grasp)."""
    from rg_sim.sim import HandSim

    sim = sim or HandSim(obj)
    shape = object_shape(obj)
    stats = {"drawn": 0, "infeasible": 0, "sim_grasp_failed": 0}

    def one() -> Pose | None:
        for _ in range(max_draws):
            p = random_pose(rng)
            stats["drawn"] += 1
            if not grasp_feasibility(shape, p).ok:
                stats["infeasible"] += 1
                continue
            if not sim.reset(obj, p, seed=0).ok:
                stats["sim_grasp_failed"] += 1
                continue
            return p
        return None

    out = []
    for _ in range(count):
        s, g = one(), one()
        if s is None or g is None:
            raise RuntimeError(f"{obj}: no feasible pose in {max_draws} draws ({stats})")
        out.append((s, g))
    return out, stats
