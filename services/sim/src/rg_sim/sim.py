"""The simulated hand: a MuJoCo model and data with the hand specification's interface.

Pure core: no Zenoh, no wall clock, no global RNG. Joint vectors are always the 12 joints in
``rg_common.hand.JOINT_NAMES`` order (D_base in metres, everything else in radians); object
poses are grasp-frame :class:`rg_common.geometry.Pose`.

``reset(object, pose, seed)`` places an object and closes the hand on it (:func:`grasp`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rg_common import hand
from rg_common.geometry import Pose

from rg_common.linkage import PALM_LINKAGE, Linkage, quantise_slide
from .mjcf import BASE_DYN, CONTROL_PERIOD_S, DEFAULT_TIMESTEP_S, PALM_DYN, build_model

PALM_INDEX = hand.JOINT_INDEX["D_base"]
BASE_INDICES = tuple(hand.JOINT_INDEX[f"{f.name}_base"] for f in hand.REVOLUTE_FINGERS)
PIVOT_INDICES = tuple(hand.JOINT_INDEX[f"{f.name}_pivot"] for f in hand.FINGERS)
ROLLER_INDICES = tuple(hand.JOINT_INDEX[f"{f.name}_roller"] for f in hand.FINGERS)


@dataclass(frozen=True)
class GraspConfig:
    finger_force_n: float = 4.0
    """Holding force of each revolute finger (sets the base servo's preload, which the controller
    keeps as its squeeze). 4 N, not 2 N: at 2 N the concave objects' grasps sit at the edge of the
    friction cone at rest (|f_t| / (mu f_n) 0.8-1.0 on three rollers) and drop on the first turn;
    the controller alone on B-E went from 35 % to 47 % of the reporting pairs (3 N and 5 N were
    worse than 4 N on the tuning pairs; ``docs/manipulation.md`` round 11). Recorded in every
    label's physics (``rg_lab.data.datagen.sim_physics``)."""
    palm_force_n: float = 1.5
    """Holding force of the palm."""
    pin_time_s: float = 0.05
    """The object is held in place while the servos load up."""
    settle_time_s: float = 0.5
    """Free settling after release."""
    lift_margin_m: float = 2e-4
    """Clearance added when the object has to be lifted off the fully lowered palm."""
    max_lift_m: float = 0.03
    workspace_margin_m: float = 0.005
    """A settled object further than this outside the workspace box counts as not grasped."""
    bisection_iterations: int = 40
    distance_horizon_m: float = 0.2
    pivot_noise_rad: float = 0.0
    """Standard deviation of the pivots' initial angles (0: every pivot starts at 0); drawn from
    the reset's seed, like the rollers' angles (the evaluation's initial joint noise)."""


@dataclass(frozen=True)
class GraspResult:
    ok: bool
    pose: Pose
    """The settled object pose."""
    requested: Pose
    placed: Pose
    """Where the object was put before closing (requested, lifted off the palm if needed)."""
    contacts: tuple[bool, ...]
    """Per finger (A, B, C, D): roller touching the object after settling."""
    targets: np.ndarray = field(compare=False)
    """The holding joint targets."""
    reason: str = ""


class HandSim:
    """One simulated hand with one object; ``step`` advances physics."""

    def __init__(self, object_name: str = "cube", timestep_s: float = DEFAULT_TIMESTEP_S,
                 control_period_s: float = CONTROL_PERIOD_S, linkage: Linkage = PALM_LINKAGE,
                 quantise_palm: bool = True):
        self.timestep_s = float(timestep_s)
        self.control_period_s = float(control_period_s)
        self.substeps = max(1, int(round(self.control_period_s / self.timestep_s)))
        self.linkage = linkage
        self.quantise_palm = quantise_palm
        self.object_name = ""
        self.load(object_name)

    # ------------------------------------------------------------------ model
    def load(self, object_name: str) -> None:
        """Switch to another object (a new model and data; the hand starts at rest)."""
        if object_name == self.object_name:
            return
        self.attach(build_model(object_name, self.timestep_s), object_name)

    def attach(self, m: mujoco.MjModel, object_name: str) -> None:
        """Use a model compiled elsewhere (a study's scene: the same hand, gravity or world geoms
        changed, another object); it must have the hand's joints and actuators and a body
        ``object`` with the free joint ``object_free``."""
        self.model = m
        self.data = mujoco.MjData(m)
        self.object_name = object_name
        jid = [m.joint(n).id for n in hand.JOINT_NAMES]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jid])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jid])
        self._act = np.array([m.actuator(n).id for n in hand.JOINT_NAMES])
        oj = m.joint("object_free").id
        self._oq = int(m.jnt_qposadr[oj])
        self._od = int(m.jnt_dofadr[oj])
        self.object_body = m.body("object").id
        self.object_geoms = tuple(g for g in range(m.ngeom) if m.geom_bodyid[g] == self.object_body)
        self.roller_geoms = tuple(m.geom(f"{f.name}_roller").id for f in hand.FINGERS)
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------ time
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    def step_control(self, periods: int = 1) -> None:
        """Advance by whole control periods (100 Hz by default)."""
        self.step(self.substeps * int(periods))

    # ------------------------------------------------------------------ joints
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._dadr].copy()

    def joint_efforts(self) -> np.ndarray:
        """Servo effort per joint (N m, N for the palm)."""
        return self.data.actuator_force[self._act].copy()

    def targets(self) -> np.ndarray:
        return self.data.ctrl[self._act].copy()

    def set_targets(self, position) -> None:
        """Position targets for all 12 joints (clipped to the limits; the palm through its linkage)."""
        q = np.clip(np.asarray(position, dtype=float), hand.JOINT_LOWER, hand.JOINT_UPPER)
        if self.quantise_palm:
            q[PALM_INDEX] = quantise_slide(self.linkage, float(q[PALM_INDEX]))
        self.data.ctrl[self._act] = q

    def set_joint_positions(self, position) -> None:
        """Teleport the hand (positions and targets, zero velocity)."""
        q = np.asarray(position, dtype=float)
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._dadr] = 0.0
        self.data.ctrl[self._act] = q

    # ------------------------------------------------------------------ object
    def object_pose(self) -> Pose:
        q = self.data.qpos[self._oq:self._oq + 7]
        return Pose.of(q[:3], q[3:])

    def set_object_pose(self, pose: Pose) -> None:
        self.data.qpos[self._oq:self._oq + 3] = pose.position
        self.data.qpos[self._oq + 3:self._oq + 7] = pose.quat
        self.data.qvel[self._od:self._od + 6] = 0.0

    # ------------------------------------------------------------------ contacts and health
    def roller_object_contacts(self):
        """Each contact between a roller and the object: (finger index, MuJoCo contact, normal
        force in N, +1 when the roller is the contact's geom1 else -1: the sign that turns the
        contact normal, which MuJoCo points from geom1 to geom2, into roller -> object)."""
        f6 = np.zeros(6)
        obj = set(self.object_geoms)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            for k, rg in enumerate(self.roller_geoms):
                if (g1 == rg and g2 in obj) or (g2 == rg and g1 in obj):
                    mujoco.mj_contactForce(self.model, self.data, i, f6)
                    yield k, c, abs(float(f6[0])), 1.0 if g1 == rg else -1.0

    def roller_contacts(self) -> np.ndarray:
        """Per finger (A, B, C, D): the normal force of its roller on the object (N)."""
        out = np.zeros(len(hand.FINGERS))
        for k, _, force, _ in self.roller_object_contacts():
            out[k] += force
        return out

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far (name -> count), only those that occurred."""
        out = {}
        for name, w in mujoco.mjtWarning.__members__.items():
            if name == "mjNWARNING":
                continue
            n = int(self.data.warning[int(w)].number)
            if n:
                out[name] = n
        return out

    def healthy(self) -> bool:
        return not self.warnings() and bool(np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))

    # ------------------------------------------------------------------ reset
    def reset(self, object_name: str, pose: Pose, seed: int = 0, config: GraspConfig | None = None) -> GraspResult:
        """Place ``object_name`` at ``pose``, close the hand on it and let it settle."""
        self.load(object_name)
        mujoco.mj_resetData(self.model, self.data)
        return grasp(self, pose, np.random.default_rng(seed), config or GraspConfig())


# ---------------------------------------------------------------------- grasp
def open_configuration(rng: np.random.Generator, pivot_noise_rad: float = 0.0) -> np.ndarray:
    """Fingers fully open, palm fully down, pivots at 0 (plus Gaussian noise of
    ``pivot_noise_rad``, clipped to their limits), rollers at seeded random angles."""
    q = np.zeros(hand.N_JOINTS)
    for i in BASE_INDICES:
        q[i] = hand.JOINT_UPPER[i]
    q[PALM_INDEX] = hand.JOINT_LOWER[PALM_INDEX]
    for i in ROLLER_INDICES:
        q[i] = rng.uniform(-math.pi, math.pi)
    if pivot_noise_rad > 0:
        idx = list(PIVOT_INDICES)
        q[idx] = np.clip(rng.normal(0.0, pivot_noise_rad, len(idx)), hand.JOINT_LOWER[idx], hand.JOINT_UPPER[idx])
    return q


def _roller_distance(sim: HandSim, finger: int, horizon_m: float) -> float:
    m, d = sim.model, sim.data
    mujoco.mj_kinematics(m, d)
    rg = sim.roller_geoms[finger]
    return min(mujoco.mj_geomDistance(m, d, rg, g, horizon_m, None) for g in sim.object_geoms)


def contact_coordinate(sim: HandSim, q: np.ndarray, finger: int, joint: int, free: float, blocked: float,
                        cfg: GraspConfig) -> tuple[float | None, str]:
    """Base coordinate where the roller first touches the object, moving from ``free`` to ``blocked``."""

    def dist(x: float) -> float:
        qq = q.copy()
        qq[joint] = x
        sim.data.qpos[sim._qadr] = qq
        return _roller_distance(sim, finger, cfg.distance_horizon_m)

    name = hand.FINGERS[finger].name
    if dist(free) < 0:
        return None, f"finger {name} overlaps the object even fully open"
    if dist(blocked) > 0:
        return None, f"finger {name} cannot reach the object"
    lo, hi = free, blocked
    for _ in range(cfg.bisection_iterations):
        mid = 0.5 * (lo + hi)
        if dist(mid) > 0:
            lo = mid
        else:
            hi = mid
    return lo, ""


def close_fingers(sim: HandSim, q: np.ndarray, contact_q: np.ndarray, targets: np.ndarray, cfg: GraspConfig) -> list[str]:
    """The revolute fingers, from ``q``, to first contact with the object (into ``contact_q``)
    and the grasp's squeeze beyond it (into ``targets``); returns why a finger could not."""
    reasons = []
    for k, f in enumerate(hand.FINGERS):
        if f.is_palm:
            continue
        j = hand.JOINT_INDEX[f"{f.name}_base"]
        x, why = contact_coordinate(sim, q, k, j, hand.JOINT_UPPER[j], hand.JOINT_LOWER[j], cfg)
        if x is None:
            reasons.append(why)
            continue
        contact_q[j] = x
        targets[j] = x - cfg.finger_force_n * hand.FINGER_LENGTH_M / BASE_DYN.stiffness
    return reasons


def grasp(sim: HandSim, pose: Pose, rng: np.random.Generator, cfg: GraspConfig) -> GraspResult:
    """Close the hand on an object placed at ``pose`` (see module doc of this package's README)."""
    q = open_configuration(rng, cfg.pivot_noise_rad)
    sim.set_joint_positions(q)
    placed = pose
    sim.set_object_pose(placed)
    palm = hand.FINGERS.index(hand.PALM)
    lo_h, hi_h = hand.PALM_LIMIT_M
    reasons: list[str] = []

    # lift the object off the fully lowered palm if they overlap
    sim.data.qpos[sim._qadr] = q
    lifted = 0.0
    for _ in range(8):
        dz = _roller_distance(sim, palm, cfg.distance_horizon_m)
        if dz >= 0:
            break
        lifted += -dz + cfg.lift_margin_m
        placed = Pose.of(pose.position + np.array([0.0, 0.0, lifted]), pose.quat)
        sim.set_object_pose(placed)
    if lifted > cfg.max_lift_m:
        reasons.append(f"object would have to be lifted {lifted * 1e3:.1f} mm off the palm")

    targets = q.copy()
    contact_q = q.copy()
    x, why = contact_coordinate(sim, q, palm, PALM_INDEX, lo_h, hi_h, cfg)
    if x is None:
        reasons.append(why)
    else:
        contact_q[PALM_INDEX] = x
        targets[PALM_INDEX] = x + cfg.palm_force_n / PALM_DYN.stiffness
    reasons += close_fingers(sim, q, contact_q, targets, cfg)

    sim.set_joint_positions(contact_q)
    sim.set_targets(targets)
    sim.set_object_pose(placed)
    mujoco.mj_forward(sim.model, sim.data)
    pin_steps = int(round(cfg.pin_time_s / sim.timestep_s))
    for _ in range(pin_steps):
        sim.step()
        sim.set_object_pose(placed)
    mujoco.mj_forward(sim.model, sim.data)
    sim.step(int(round(cfg.settle_time_s / sim.timestep_s)))

    settled = sim.object_pose() if np.all(np.isfinite(sim.data.qpos)) else placed
    forces = sim.roller_contacts()
    contacts = tuple(bool(f > 0) for f in forces)
    if not all(contacts):
        reasons.append("no contact on " + ", ".join(f.name for f, c in zip(hand.FINGERS, contacts) if not c))
    if not hand.in_workspace(settled.position, cfg.workspace_margin_m):
        reasons.append("settled outside the workspace")
    if not sim.healthy():
        reasons.append(f"simulation unhealthy: {sim.warnings()}")
    return GraspResult(ok=not reasons, pose=settled, requested=pose, placed=placed, contacts=contacts,
                       targets=sim.targets(), reason="; ".join(reasons))
