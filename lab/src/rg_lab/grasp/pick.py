"""``rg lab pick``: the paper's section V-B in simulation: picking objects off a table with the
hand mounted upside down, "solely through rolling until the object reaches the roller on the
prismatic joint".

Scene (:func:`pick_model`): the same generated hand, turned palm-down: in the grasp frame
gravity now points along +z (from the palm toward the object), and a table (a static box,
colliding with the object only) fills z >= ``table_z_m``. The paper's six objects are built as
MuJoCo bodies (:data:`SHAPES`): two cylinders of different materials (friction 1.0 and 0.5
against the rollers), a triangular prism, a cube, a sphere and a tetrahedron, sized for the hand.

Pick primitive (:func:`pick`), per trial:

1. the hand fully open (palm at the bottom of its stroke), the object resting on the table at a
   seeded offset and yaw; it settles;
2. the three revolute fingers close to contact and squeeze (the sim's grasp preload), the palm
   stays down; settle;
3. the aim-and-roll controller (``AimAndRollPolicy``, contact flags from the roller forces)
   drives the object ``lift_m`` along -z (away from the table, toward the palm), orientation
   kept; the palm finger, not yet touching, closes as the controller does for a finger that lost
   contact, until the object reaches it;
4. press: the palm's slide target rises (``PALM_PRESS_STEP_M`` a control step) until its roller
   pushes with ``PALM_PRESS_N`` (the grasp's palm preload), at most ``PRESS_S``;
5. hold the targets for ``hold_s``.

Success: the object's gap to the table is at least ``--min-gap-m`` (2 cm) at the end and it did
not touch the table during the hold. Five trials per object with randomised placement and
friction (x ``FRICTION_RANGE``); ``results.jsonl``, ``summary.md`` and one Rerun recording per
object (the first trial) in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, quat_from_axis_angle

GRAVITY_M_S2 = 9.81
TABLE_Z_M = 0.05
"""The table's surface (grasp frame): an object's far side rests here before the pick."""
LIFT_M = 0.03
MIN_GAP_M = 0.02
HOLD_S = 2.0
PLACE_JITTER_M = 0.004
FRICTION_RANGE = (0.8, 1.2)
ROLL_STEPS = 900
SETTLE_S = 0.4
PALM_PRESS_N = 1.5
PALM_PRESS_STEP_M = 2e-4
PRESS_S = 1.0


@dataclass(frozen=True)
class Shape:
    """One pick object: its MJCF geom (object frame, centred on its centre of mass) and the
    distance from its centre to the face or point it rests on."""

    geom: str
    rest_m: float
    """Centre to the table along the table normal when resting."""
    friction: float = 1.0
    mass_kg: float = 0.08
    asset: str = ""


def _prism_vertices(side_m: float, length_m: float) -> np.ndarray:
    # standing on a triangular face: an equilateral triangle in the x-y plane, extruded along z
    r = side_m / math.sqrt(3.0)
    tri = [(r * math.cos(a), r * math.sin(a)) for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    return np.array([[x, y, z] for x, y in tri for z in (-length_m / 2, length_m / 2)])


def _tetra_vertices(edge_m: float) -> np.ndarray:
    # one face down (toward +z, the table), apex toward the palm; centred on the centroid
    r = edge_m / math.sqrt(3.0)
    h = edge_m * math.sqrt(2.0 / 3.0)
    base = [[r * math.cos(a), r * math.sin(a), 0.25 * h] for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    return np.array(base + [[0.0, 0.0, -0.75 * h]])


def _mesh(name: str, v: np.ndarray) -> str:
    return f'<mesh name="{name}" vertex="{" ".join(f"{x:.6f}" for x in v.ravel())}"/>'


PRISM_SIDE_M, PRISM_LEN_M = 0.075, 0.055
TETRA_EDGE_M = 0.075
SHAPES: dict[str, Shape] = {
    "cylinder_leather": Shape('<geom type="cylinder" size="0.028 0.03" class="object"/>', 0.03, friction=1.0),
    "cylinder_plastic": Shape('<geom type="cylinder" size="0.028 0.03" class="object"/>', 0.03, friction=0.5),
    "prism": Shape('<geom type="mesh" mesh="pick_prism" class="object"/>', PRISM_LEN_M / 2,
                   asset=_mesh("pick_prism", _prism_vertices(PRISM_SIDE_M, PRISM_LEN_M))),
    "cube": Shape('<geom type="box" size="0.028 0.028 0.028" class="object"/>', 0.028),
    "sphere": Shape('<geom type="sphere" size="0.03" class="object"/>', 0.03),
    "tetrahedron": Shape('<geom type="mesh" mesh="pick_tetra" class="object"/>', 0.25 * TETRA_EDGE_M * math.sqrt(2.0 / 3.0),
                         asset=_mesh("pick_tetra", _tetra_vertices(TETRA_EDGE_M))),
}


def pick_model(shape: str, friction_scale: float = 1.0, table_z_m: float = TABLE_Z_M) -> mujoco.MjModel:
    """The upside-down hand, the table and one of :data:`SHAPES` as the body ``object``."""
    from rg_sim.mjcf import FRICTION, hand_xml

    s = SHAPES[shape]
    mu = s.friction * friction_scale
    hand_part = hand_xml().replace('gravity="0 0 -9.81"', f'gravity="0 0 {GRAVITY_M_S2}"')
    geom = s.geom.replace('class="object"', f'class="object" mass="{s.mass_kg}" friction="{mu:.4f} {FRICTION[1]} {FRICTION[2]}" priority="1"')
    scene = "\n".join([
        '<mujoco model="roller_grasper_v3 upside-down pick">',
        '  <include file="hand.xml"/>',
        f'  <asset>{s.asset}</asset>' if s.asset else '',
        '  <worldbody>',
        f'    <geom name="table" type="box" size="0.2 0.2 0.01" pos="0 0 {table_z_m + 0.01}" contype="1" conaffinity="0" group="1" rgba="0.6 0.5 0.4 1"/>',
        '    <body name="object">',
        '      <freejoint name="object_free"/>',
        f'      {geom}',
        '    </body>',
        '  </worldbody>',
        '</mujoco>',
    ])
    return mujoco.MjModel.from_xml_string(scene, assets={"hand.xml": hand_part.encode()})


def table_gap_m(sim) -> float:
    """Distance between the object and the table (negative: penetrating)."""
    m, d = sim.model, sim.data
    table = m.geom("table").id
    mujoco.mj_kinematics(m, d)
    return min(mujoco.mj_geomDistance(m, d, g, table, 0.2, None) for g in sim.object_geoms)


def touches_table(sim) -> bool:
    table = sim.model.geom("table").id
    obj = set(sim.object_geoms)
    for i in range(sim.data.ncon):
        c = sim.data.contact[i]
        if (c.geom1 == table and c.geom2 in obj) or (c.geom2 == table and c.geom1 in obj):
            return True
    return False


def _close_fingers(sim, cfg) -> np.ndarray:
    """Revolute fingers to first contact and the grasp's squeeze (the sim's own closing); the
    palm stays down."""
    from rg_sim.sim import close_fingers

    q = sim.joint_positions()
    contact_q, targets = q.copy(), q.copy()
    why = close_fingers(sim, q, contact_q, targets, cfg)
    if why:
        raise RuntimeError("; ".join(why))
    sim.data.qpos[sim._qadr] = contact_q
    return targets


def pick(sim, shape: str, seed: int, lift_m: float = LIFT_M, hold_s: float = HOLD_S, min_gap_m: float = MIN_GAP_M,
         roll_steps: int = ROLL_STEPS, trajectory: list | None = None) -> dict:
    """One pick trial on ``sim`` (attached to a :func:`pick_model`); returns the trial's row."""
    from rg_controller.core import ControllerConfig
    from rg_controller.policy import AimAndRollPolicy
    from rg_lab.batch import Observation
    from rg_sim.sim import GraspConfig, open_configuration

    rng = np.random.default_rng(seed)
    m, d = sim.model, sim.data
    mujoco.mj_resetData(m, d)
    sim.set_joint_positions(open_configuration(rng))
    offset = rng.uniform(-PLACE_JITTER_M, PLACE_JITTER_M, size=2)
    yaw = rng.uniform(-math.pi, math.pi)
    start = Pose.of([offset[0], offset[1], TABLE_Z_M - SHAPES[shape].rest_m - 1e-4],
                    quat_from_axis_angle([0.0, 0.0, 1.0], yaw))
    sim.set_object_pose(start)
    mujoco.mj_forward(m, d)
    sim.step(int(SETTLE_S / sim.timestep_s))
    row = {"object": shape, "seed": seed, "start": sim.object_pose().to_dict()}
    try:
        targets = _close_fingers(sim, GraspConfig())
    except RuntimeError as e:
        return row | {"success": False, "reason": f"cannot close: {e}"}
    sim.set_targets(targets)
    mujoco.mj_forward(m, d)
    sim.step(int(SETTLE_S / sim.timestep_s))
    rested = sim.object_pose()
    goal = Pose.of(rested.position - np.array([0.0, 0.0, lift_m]), rested.quat)
    policy = AimAndRollPolicy(goal, ControllerConfig(max_steps=roll_steps))
    steps = 0
    for k in range(roll_steps):
        pose = sim.object_pose()
        obs = Observation(k, 0.0, sim.joint_positions(), sim.joint_velocities(), sim.targets(), pose.position, pose.quat,
                          sim.roller_contacts())
        tgt = policy(obs)
        if tgt is None:
            break
        sim.set_targets(tgt)
        sim.step(sim.substeps)
        steps += 1
        if trajectory is not None and k % 4 == 0:
            trajectory.append((sim.object_pose(), sim.joint_positions()))
    palm = hand.FINGERS.index(hand.PALM)
    palm_joint = hand.JOINT_INDEX[f"{hand.PALM.name}_base"]
    tgt = sim.targets()
    for _ in range(int(round(PRESS_S / sim.control_period_s))):
        if sim.roller_contacts()[palm] >= PALM_PRESS_N:
            break
        tgt[palm_joint] = min(tgt[palm_joint] + PALM_PRESS_STEP_M, hand.JOINT_UPPER[palm_joint])
        sim.set_targets(tgt)
        sim.step(sim.substeps)
    touched = False
    for k in range(int(round(hold_s / sim.control_period_s))):
        sim.step(sim.substeps)
        touched |= touches_table(sim)
        if trajectory is not None and k % 8 == 0:
            trajectory.append((sim.object_pose(), sim.joint_positions()))
    gap = table_gap_m(sim)
    forces = sim.roller_contacts()
    ok = gap >= min_gap_m and not touched and bool(np.all(np.isfinite(d.qpos)))
    reason = "" if ok else ("touched the table during the hold" if touched else f"gap {gap * 1e3:.1f} mm < {min_gap_m * 1e3:.0f} mm")
    if ok and forces[palm] <= 0.0:
        ok, reason = False, "the palm roller does not touch the object"
    return row | {"success": ok, "reason": reason, "gap_m": gap, "steps": steps, "termination": policy.termination.value,
                  "palm_force_n": float(forces[palm]), "roller_forces_n": forces.tolist(),
                  "final": sim.object_pose().to_dict()}


def record(shape: str, trajectory: list, path: Path) -> None:
    """A Rerun recording of one pick: the object's pose and the joints over time."""
    import rerun as rr

    from rg_common.geometry import wxyz_to_xyzw

    rec = rr.RecordingStream("rg_lab_pick")
    rec.save(str(path))
    rec.log("table", rr.Boxes3D(centers=[[0, 0, TABLE_Z_M + 0.005]], half_sizes=[[0.08, 0.08, 0.005]]), static=True)
    for k, (pose, q) in enumerate(trajectory):
        rec.set_time("step", sequence=k)
        rec.log("object", rr.Transform3D(translation=pose.position, quaternion=rr.Quaternion(xyzw=wxyz_to_xyzw(pose.quat))))
        rec.log("object/marker", rr.Points3D([[0, 0, 0]], radii=0.01))
        for name, value in zip(hand.JOINT_NAMES, q):
            rec.log(f"joints/{name}", rr.Scalars(float(value)))
    rec.flush()


def main(argv: list[str] | None = None) -> int:
    from rg_sim.sim import HandSim
    from tqdm import tqdm

    p = argparse.ArgumentParser(prog="rg lab pick", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/pick")
    p.add_argument("--objects", default=",".join(SHAPES))
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--record", action=argparse.BooleanOptionalAction, default=True, help="a Rerun recording of each object's first trial")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    sim = HandSim("cube")
    with (out / "results.jsonl").open("w") as f:
        for shape in tqdm([s for s in a.objects.split(",") if s], desc="objects"):
            for t in range(a.trials):
                seed = a.seed * 1000 + t
                scale = float(np.random.default_rng(seed + 7919).uniform(*FRICTION_RANGE))
                sim.attach(pick_model(shape, scale), f"pick:{shape}")
                traj: list | None = [] if (a.record and t == 0) else None
                row = pick(sim, shape, seed, trajectory=traj) | {"friction_scale": scale}
                f.write(json.dumps(row) + "\n")
                rows.append(row)
                if traj:
                    record(shape, traj, out / f"pick_{shape}.rrd")
    lines = ["# Upside-down picking (paper V-B) in simulation", "",
             f"Command: `uv run rg lab pick {' '.join(argv or [])}`. Success: gap to the table >= {MIN_GAP_M * 100:.0f} cm "
             f"after the pick and no table contact during a {HOLD_S:.0f} s hold.", "",
             "| object | successes | median gap (mm) | failures |", "|---|---|---|---|"]
    for shape in dict.fromkeys(r["object"] for r in rows):
        rs = [r for r in rows if r["object"] == shape]
        gaps = [r["gap_m"] for r in rs if "gap_m" in r]
        why = "; ".join(sorted({r["reason"] for r in rs if not r["success"]}))
        lines.append(f"| {shape} | {sum(r['success'] for r in rs)}/{len(rs)} | {np.median(gaps) * 1e3:.1f} | {why} |" if gaps
                     else f"| {shape} | 0/{len(rs)} | - | {why} |")
    total = sum(r["success"] for r in rows)
    lines += ["", f"Total: {total}/{len(rows)} (the paper: 30/30 on the real hand)."]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0
