"""MJCF of the Roller Grasper V3, generated from the hand specification (rg_common.hand).

The model lives in the grasp frame of the contract: origin at the nominal object centre,
gravity along -z. Every body of the hand is an un-rotated frame placed at a joint, and every
joint axis is written in that frame, so at qpos = 0 the axes are exactly hand.py's:

* revolute finger i: body ``<F>_finger`` at the base hinge ``p_b`` with hinge ``<F>_base``
  about ``z1 = n x z``; child ``<F>_steer`` at ``p_b + L z`` (the roller centre at base angle
  0) with hinge ``<F>_pivot`` about ``n`` (= z2 at base angle 0); child ``<F>_roller`` at the
  same point with hinge ``<F>_roller`` about ``z1`` (the roller axis at pivot 0).
* palm D: body ``D_finger`` at the carriage origin with slide ``D_base`` along +z; child
  ``D_steer`` 0.04 m above it (the roller centre) with hinge ``D_pivot`` about +z; child
  ``D_roller`` with hinge ``D_roller`` about +x.

Right-handed MuJoCo hinges then reproduce hand.py: rotating ``n`` by theta about ``z1`` gives
``n cos + z sin`` (positive base angles open the finger), rotating ``z1`` by phi about ``z2``
gives ``z1 cos + (z2 x z1) sin``.

Files: ``python -m rg_sim.mjcf write`` writes ``model/hand.xml``, ``model/scene.xml`` and
``model/objects/<name>.xml``; ``python -m rg_sim.mjcf check`` fails when they are stale. The
in-memory model is compiled from exactly those strings (``build_model``).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from rg_common import hand
from rg_common.objects import OBJECT_NAMES

from rg_common.object_geometry import SINGLE_PART_MASS_KG, ObjectModel, object_model

MODEL_DIR = Path(__file__).resolve().parent / "model"
HAND_FILE = "hand.xml"
SCENE_FILE = "scene.xml"
DEFAULT_SCENE_OBJECT = "cube"

DEFAULT_TIMESTEP_S = 0.0002
"""Physics step, chosen by ``rg lab timestep-study`` (see model/README.md)."""
CONTROL_PERIOD_S = 0.01
"""The controller's rate (100 Hz), as on the real hand and in the authors' simulation."""

# ------------------------------------------------------------------ contact
FRICTION = (1.0, 0.005, 0.0001)
"""Sliding, torsional (m), rolling (m): MuJoCo's defaults, the authors' values."""
CONDIM = 4
"""Sliding + torsional friction: silicone rollers resist spinning about the contact normal; condim 6
would also resist rolling, the very motion the rollers make."""
SOLREF = (0.004, 1.0)
"""Contact time constant 4 ms, critically damped. MuJoCo silently clamps time constants below
two steps, so the authors' 1 ms would mean different contacts at steps above 0.5 ms; 4 ms is
valid for every step compared (<= 2 ms), so the contact model is the same whatever the step."""
SOLIMP = (0.95, 0.95, 0.01)
IMPRATIO = 100.0
"""Friction-to-normal impedance ratio (elliptic cones). MuJoCo's soft friction lets a held object
creep; over 10 s of holding the cube crept 0.05 mm/s at impratio 1 and 10 and 0.009 mm/s at 100.
(Their code: the default 1.)"""


# ------------------------------------------------------------------ joints
@dataclass(frozen=True)
class JointDynamics:
    """Position servo and passive properties of one joint kind, in joint units.

    ``stiffness`` is the servo's kp in joint space: the authors' motor-space kp times gear^2
    (a position actuator with gear g acting on g*q). ``damping`` is the passive joint
    damping, ``kv`` the servo's velocity gain, ``armature`` the reflected rotor inertia.
    """

    stiffness: float
    damping: float
    kv: float
    armature: float


BASE_DYN = JointDynamics(stiffness=0.75 * hand.GEAR["base"] ** 2, damping=0.1, kv=0.2, armature=0.002)
PIVOT_DYN = JointDynamics(stiffness=1.0 * hand.GEAR["pivot"] ** 2, damping=0.1, kv=0.35, armature=5e-4)
ROLLER_DYN = JointDynamics(stiffness=1.0 * hand.GEAR["roller"] ** 2, damping=0.005, kv=0.005, armature=2e-5)
PALM_DYN = JointDynamics(stiffness=0.75 * hand.GEAR["palm"] ** 2, damping=0.3, kv=15.0, armature=0.1)
"""Stiffness from the facts sheet (kp * gear^2); damping and armature ours (near-critical
damping at the inertias below and stable up to a 2 ms step; the authors' kv * gear^2 of 27 and
4000 would make base and palm time constants of 4 s and 13 s)."""

# ------------------------------------------------------------------ masses (assumptions)
GRAVCOMP = 1
"""Hand bodies are gravity-compensated: the real servos hold their links' weight at the
commanded position (integral action, stiff gearing), so a target means a position."""
LINK_MASS_KG = 0.05
STEER_MASS_KG = 0.01
ROLLER_MASS_KG = 0.03
CARRIAGE_MASS_KG = 0.05
STEER_INERTIA = 1e-6
LINK_VIS_RADIUS_M = 0.006
PALM_STEER_HEIGHT_M = hand.PALM_ROLLER_Z_AT_ZERO_M - hand.PALM_BASE_Z_M
PLATE_HALF_M = (0.09, 0.09, 0.005)
PLATE_TOP_Z_M = hand.FINGER_BASE_Z_M - 0.01
"""The hand's base plate (collides with the object only: a dropped object lands on it)."""



def _fmt(x: float) -> str:
    """Compact, exact-enough decimal for MJCF (9 significant digits; no '-0')."""
    v = float(x)
    if abs(v) < 1e-12:
        return "0"
    return f"{v:.9g}"


def object_assets(om: ObjectModel) -> str:
    lines = []
    for i, p in enumerate(om.parts):
        if p.rounded:
            v = p.vertices() - np.asarray(p.centre_m)
            verts = " ".join(_fmt(x) for x in v.ravel())
            lines.append(f'    <mesh name="{om.name}_part{i}" vertex="{verts}"/>')
    return "\n".join(lines)

def object_geoms(om: ObjectModel, indent: str = "      ") -> str:
    mass_attr = (lambda: f'density="{_fmt(om.part_density_kg_m3())}"') if om.multi_part else (lambda: f'mass="{_fmt(SINGLE_PART_MASS_KG)}"')
    lines = []
    for i, p in enumerate(om.parts):
        pos = " ".join(_fmt(x) for x in p.centre_m)
        if p.rounded:
            lines.append(f'{indent}<geom name="object_g{i}" class="object" type="mesh" mesh="{om.name}_part{i}" pos="{pos}" {mass_attr()}/>')
        else:
            size = " ".join(_fmt(x) for x in p.half_m)
            lines.append(f'{indent}<geom name="object_g{i}" class="object" type="box" size="{size}" pos="{pos}" {mass_attr()}/>')
    return "\n".join(lines)


def _v(x) -> str:
    return " ".join(_fmt(float(c)) for c in x)


def _defaults() -> str:
    def joint_cls(name: str, d: JointDynamics, limited: bool) -> str:
        lim = "true" if limited else "false"
        return (f'    <default class="{name}">\n'
                f'      <joint damping="{_fmt(d.damping)}" armature="{_fmt(d.armature)}" limited="{lim}"/>\n'
                f'      <position kp="{_fmt(d.stiffness)}" kv="{_fmt(d.kv)}" ctrllimited="{lim}"/>\n'
                f'    </default>')

    return "\n".join([
        '  <default>',
        f'    <geom friction="{_v(FRICTION)}" condim="{CONDIM}" solref="{_v(SOLREF)}" solimp="{_v(SOLIMP)}"/>',
        joint_cls("base", BASE_DYN, True),
        joint_cls("pivot", PIVOT_DYN, True),
        joint_cls("roller", ROLLER_DYN, False).replace(
            "    </default>", '      <geom type="sphere" contype="1" conaffinity="0" group="2" rgba="0.85 0.45 0.2 1"/>\n    </default>'),
        joint_cls("palm", PALM_DYN, True),
        '    <default class="visual">',
        '      <geom contype="0" conaffinity="0" group="1" mass="0" rgba="0.35 0.35 0.4 1"/>',
        '    </default>',
        '    <default class="plate">',
        '      <geom type="box" contype="1" conaffinity="0" group="1" rgba="0.25 0.25 0.28 1"/>',
        '    </default>',
        '    <default class="object">',
        '      <geom contype="0" conaffinity="1" group="3" rgba="0.2 0.55 0.85 1"/>',
        '    </default>',
        '  </default>',
    ])


def _roller_bodies(f: hand.FingerSpec, axis, indent: str) -> str:
    r = hand.ROLLER_RADIUS_M
    i_r = 0.4 * ROLLER_MASS_KG * r * r
    return "\n".join([
        f'{indent}<body name="{f.name}_roller" gravcomp="{GRAVCOMP}">',
        f'{indent}  <inertial pos="0 0 0" mass="{_fmt(ROLLER_MASS_KG)}" diaginertia="{_v([i_r] * 3)}"/>',
        f'{indent}  <joint name="{f.name}_roller" class="roller" axis="{_v(axis)}"/>',
        f'{indent}  <geom name="{f.name}_roller" class="roller" size="{_fmt(r)}"/>',
        f'{indent}  <geom class="visual" type="cylinder" fromto="{_v(-0.6 * r * np.asarray(axis))} {_v(0.6 * r * np.asarray(axis))}" size="{_fmt(0.45 * r)}" rgba="0.9 0.9 0.9 1"/>',
        f'{indent}  <site name="{f.name}_roller_centre" size="0.002"/>',
        f'{indent}</body>',
    ])


def _revolute_finger(f: hand.FingerSpec) -> str:
    L = hand.FINGER_LENGTH_M
    z1 = f.base_axis
    n = np.asarray(f.inward_normal)
    i_link = LINK_MASS_KG * L * L / 12.0
    return "\n".join([
        f'    <body name="{f.name}_finger" pos="{_v(f.base_pos_m)}" gravcomp="{GRAVCOMP}">',
        f'      <inertial pos="0 0 {_fmt(L / 2)}" mass="{_fmt(LINK_MASS_KG)}" diaginertia="{_v([i_link, i_link, 1e-6])}"/>',
        f'      <joint name="{f.name}_base" class="base" axis="{_v(z1)}"/>',
        f'      <geom class="visual" type="capsule" fromto="0 0 0 0 0 {_fmt(L - 1.2 * hand.ROLLER_RADIUS_M)}" size="{_fmt(LINK_VIS_RADIUS_M)}"/>',
        f'      <body name="{f.name}_steer" pos="0 0 {_fmt(L)}" gravcomp="{GRAVCOMP}">',
        f'        <inertial pos="0 0 0" mass="{_fmt(STEER_MASS_KG)}" diaginertia="{_v([STEER_INERTIA] * 3)}"/>',
        f'        <joint name="{f.name}_pivot" class="pivot" axis="{_v(n)}"/>',
        _roller_bodies(f, z1, "        "),
        '      </body>',
        '    </body>',
    ])


def _palm(f: hand.FingerSpec) -> str:
    h = PALM_STEER_HEIGHT_M
    return "\n".join([
        f'    <body name="{f.name}_finger" pos="{_v(f.base_pos_m)}" gravcomp="{GRAVCOMP}">',
        f'      <inertial pos="0 0 0" mass="{_fmt(CARRIAGE_MASS_KG)}" diaginertia="1e-5 1e-5 1e-5"/>',
        f'      <joint name="{f.name}_base" class="palm" type="slide" axis="0 0 1"/>',
        f'      <geom class="visual" type="cylinder" fromto="0 0 -0.01 0 0 {_fmt(h - 1.2 * hand.ROLLER_RADIUS_M)}" size="0.012"/>',
        f'      <body name="{f.name}_steer" pos="0 0 {_fmt(h)}" gravcomp="{GRAVCOMP}">',
        f'        <inertial pos="0 0 0" mass="{_fmt(STEER_MASS_KG)}" diaginertia="{_v([STEER_INERTIA] * 3)}"/>',
        f'        <joint name="{f.name}_pivot" class="pivot" axis="0 0 1"/>',
        _roller_bodies(f, (1.0, 0.0, 0.0), "        "),
        '      </body>',
        '    </body>',
    ])


def _actuators() -> str:
    lines = ['  <actuator>']
    for j in hand.JOINTS:
        cls = "palm" if j.unit == "m" else j.kind.value
        rng = f' ctrlrange="{_fmt(j.lower)} {_fmt(j.upper)}"' if math.isfinite(j.lower) else ""
        lines.append(f'    <position name="{j.name}" class="{cls}" joint="{j.name}"{rng}/>')
    lines.append('  </actuator>')
    return "\n".join(lines)


def _joint_ranges() -> dict[str, str]:
    return {j.name: f'{_fmt(j.lower)} {_fmt(j.upper)}' for j in hand.JOINTS if math.isfinite(j.lower)}


def hand_xml(timestep_s: float = DEFAULT_TIMESTEP_S) -> str:
    """The hand: options, defaults, bodies and position actuators (no object)."""
    bodies = [(_palm(f) if f.is_palm else _revolute_finger(f)) for f in hand.FINGERS]
    xml = "\n".join([
        '<!-- Generated by `python -m rg_sim.mjcf write` from rg_common.hand; do not edit. -->',
        '<mujoco model="roller_grasper_v3">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_fmt(timestep_s)}" integrator="implicitfast" cone="elliptic" solver="Newton" impratio="{_fmt(IMPRATIO)}" gravity="0 0 -9.81"/>',
        _defaults(),
        '  <worldbody>',
        f'    <geom name="base_plate" class="plate" size="{_v(PLATE_HALF_M)}" pos="0 0 {_fmt(PLATE_TOP_Z_M - PLATE_HALF_M[2])}"/>',
        *bodies,
        '  </worldbody>',
        _actuators(),
        '</mujoco>',
        '',
    ])
    # joint ranges are written on each joint (after the class defaults)
    for name, rng in _joint_ranges().items():
        xml = xml.replace(f'<joint name="{name}" ', f'<joint name="{name}" range="{rng}" ', 1)
    return xml


def object_file(name: str) -> str:
    return f"objects/{name}.xml"


def object_xml(name: str) -> str:
    """One known object as a free body named ``object`` (an includable MJCF file)."""
    om = object_model(name)
    assets = object_assets(om)
    parts = [
        f'<!-- Generated by `python -m rg_sim.mjcf write` from rg_common.object_geometry ({name}); do not edit. -->',
        f'<mujoco model="{name}">',
    ]
    if assets:
        parts += ['  <asset>', assets.replace("    <mesh", "    <mesh"), '  </asset>']
    parts += [
        '  <worldbody>',
        '    <body name="object">',
        '      <freejoint name="object_free"/>',
        object_geoms(om),
        '    </body>',
        '  </worldbody>',
        '</mujoco>',
        '',
    ]
    return "\n".join(parts)


def scene_xml(object_name: str = DEFAULT_SCENE_OBJECT) -> str:
    """The scene: the hand, one object and a light. Swap the object by its include."""
    return "\n".join([
        '<!-- Generated by `python -m rg_sim.mjcf write`; do not edit. Grasp frame: origin at the',
        '     nominal object centre, z from the palm toward the object, y toward finger A. -->',
        '<mujoco model="roller_grasper_v3 scene">',
        f'  <include file="{HAND_FILE}"/>',
        f'  <include file="{object_file(object_name)}"/>',
        '  <visual>',
        '    <global azimuth="120" elevation="-25"/>',
        '  </visual>',
        '  <worldbody>',
        '    <light pos="0 -0.3 0.4" dir="0 0.6 -0.8" directional="true"/>',
        '  </worldbody>',
        '</mujoco>',
        '',
    ])


def generated_files() -> dict[str, str]:
    """Relative path under model/ -> content, for every generated file."""
    files = {HAND_FILE: hand_xml(), SCENE_FILE: scene_xml()}
    for name in OBJECT_NAMES:
        files[object_file(name)] = object_xml(name)
    return files


@lru_cache(maxsize=32)
def _compiled(object_name: str, timestep_s: float) -> mujoco.MjModel:
    if object_name not in OBJECT_NAMES:
        raise KeyError(f"unknown object {object_name!r}; known: {', '.join(OBJECT_NAMES)}")
    assets = {HAND_FILE: hand_xml(timestep_s).encode(), object_file(object_name): object_xml(object_name).encode()}
    return mujoco.MjModel.from_xml_string(scene_xml(object_name), assets=assets)


def build_model(object_name: str = DEFAULT_SCENE_OBJECT, timestep_s: float = DEFAULT_TIMESTEP_S) -> mujoco.MjModel:
    """Compiled scene with one object. Cached: treat the returned model as read-only."""
    return _compiled(object_name, float(timestep_s))


def write(model_dir: Path = MODEL_DIR) -> list[Path]:
    out = []
    for rel, text in generated_files().items():
        p = model_dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
        out.append(p)
    return out


def stale(model_dir: Path = MODEL_DIR) -> list[str]:
    """Generated files that are missing or differ from the generator's output."""
    bad = []
    for rel, text in generated_files().items():
        p = model_dir / rel
        if not p.is_file() or p.read_text() != text:
            bad.append(rel)
    return bad


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rg_sim.mjcf", description="Write or check the generated MJCF files")
    p.add_argument("action", choices=("write", "check"))
    args = p.parse_args(argv)
    if args.action == "write":
        for f in write():
            print(f"wrote {f.relative_to(MODEL_DIR.parent)}")
        return 0
    bad = stale()
    if bad:
        print(f"stale generated model files (run `python -m rg_sim.mjcf write`): {', '.join(bad)}", file=sys.stderr)
        return 1
    print("model files up to date")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
