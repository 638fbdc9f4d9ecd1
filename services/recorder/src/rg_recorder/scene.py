"""The 3-D scene of a recording: the hand posed from ``state/rollers``, objects as their shapes,
plan waypoints and the goal as oriented ghosts, and the default blueprint. Pure: every function
returns log operations (:class:`~rg_recorder.core.LogOp`).

* **Hand** (``/scene/hand``): forward kinematics of :mod:`rg_common.hand` (the hand
  specification, not the sim, so hardware recordings draw the same): per finger the link from the
  base hinge (palm: the carriage) to the roller centre, the roller as a sphere, a marker on the
  roller's equator turned by the roller angle about the spin axis (rolling shows), and the
  pivot axis. Logged at most every ``HAND_PERIOD_S`` of the ``stamp`` timeline.
* **Objects**: the convex parts of the known object (``rg_common.object_geometry``) as a mesh
  in the object frame, under every pose stream (``/<key>/shape``); the name comes from the
  pose's ``object`` field, else the last name seen on any stream, else the cube. Logged when
  it changes. The tracked pose (``state/object_pose``) and, in sim, the true pose
  (``state/sim/object_pose_truth``) are drawn side by side in their own colours.
* **Ghosts**: each plan waypoint (``/<plan key>/ghosts/<i>``) and the goal the controller drives
  to (``/<progress key>/goal``) as a translucent copy of the object at that pose.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rg_common import hand, keys
from rg_common.geometry import Pose, wxyz_to_xyzw
from rg_common.object_geometry import object_model
from rg_common.objects import OBJECTS

from .ops import LogOp

HAND_PERIOD_S = 0.02
"""The hand is redrawn at most at 50 Hz of stamp time (a 200 Hz state stream costs 4x less)."""
SCENE = "scene"
LINK_RADIUS_M = 0.004
MARKER_RADIUS_M = 0.004
PIVOT_AXIS_LENGTH_M = 0.03
ROLLER_COLOR = (217, 115, 51, 200)
MARKER_COLOR = (250, 250, 250, 255)
LINK_COLOR = (90, 90, 102, 255)
PIVOT_COLOR = (40, 160, 90, 255)
COLORS = {"tracked": (51, 140, 217, 255), "truth": (230, 200, 60, 160), "ghost": (120, 200, 120, 70),
          "goal": (220, 80, 80, 90)}


def _log_op(path: str, *archetypes, static: bool = False) -> LogOp:
    return LogOp(path, tuple(archetypes), static)


# ------------------------------------------------------------------ hand
def hand_geometry(position: np.ndarray) -> dict[str, np.ndarray]:
    """Per finger (A, B, C, D): base point, roller centre, spin axis, pivot axis and the roller
    marker's position, from the 12 joint positions in spec order."""
    q = np.asarray(position, dtype=float)
    out = {k: np.zeros((len(hand.FINGERS), 3)) for k in ("base", "centre", "spin", "pivot", "marker")}
    for k, f in enumerate(hand.FINGERS):
        b = q[hand.JOINT_INDEX[f"{f.name}_base"]]
        phi = q[hand.JOINT_INDEX[f"{f.name}_pivot"]]
        theta = q[hand.JOINT_INDEX[f"{f.name}_roller"]]
        centre, z2, _ = hand.finger_frames(f, b)
        spin = hand.roller_axis(f, b, phi)
        e1 = z2 - np.dot(z2, spin) * spin  # a direction on the roller's equator, fixed to the pivot
        e1 /= np.linalg.norm(e1)
        e2 = hand.cross3(spin, e1)
        base = np.array([0.0, 0.0, hand.PALM_BASE_Z_M]) if f.is_palm else np.asarray(f.base_pos_m, dtype=float)
        out["base"][k] = base
        out["centre"][k] = centre
        out["spin"][k] = spin
        out["pivot"][k] = z2
        out["marker"][k] = centre + hand.ROLLER_RADIUS_M * (math.cos(theta) * e1 + math.sin(theta) * e2)
    return out


def hand_ops(hand_id: str, position) -> list:
    g = hand_geometry(position)
    root = f"/{SCENE}/hand"
    r = hand.ROLLER_RADIUS_M
    names = [f.name for f in hand.FINGERS]
    return [
        _log_op(f"{root}/links", rr.LineStrips3D(np.stack([g["base"], g["centre"]], axis=1), radii=LINK_RADIUS_M,
                                                  colors=[LINK_COLOR], labels=names)),
        _log_op(f"{root}/rollers", rr.Ellipsoids3D(centers=g["centre"], half_sizes=[[r, r, r]] * len(names),
                                                   colors=[ROLLER_COLOR], fill_mode="solid")),
        _log_op(f"{root}/roller_markers", rr.Points3D(g["marker"], radii=MARKER_RADIUS_M, colors=[MARKER_COLOR])),
        _log_op(f"{root}/pivot_axes", rr.Arrows3D(origins=g["centre"], vectors=g["pivot"] * PIVOT_AXIS_LENGTH_M,
                                                  colors=[PIVOT_COLOR])),
    ]


# ------------------------------------------------------------------ objects
@cache
def object_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of the object's convex parts, object frame, outward winding."""
    verts, tris, offset = [], [], 0
    for part in object_model(name).parts:
        v, t = part.mesh()
        verts.append(v)
        tris.append(t + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(tris)


def shape_op(path: str, name: str, color) -> object:
    v, t = object_mesh(name)
    return _log_op(path, rr.Mesh3D(vertex_positions=v, triangle_indices=t, albedo_factor=color))


def pose_transform(path: str, pose: Pose) -> object:
    return _log_op(path, rr.Transform3D(translation=list(pose.pos_m), quaternion=rr.Quaternion(xyzw=wxyz_to_xyzw(pose.quat_wxyz))))


def pose_color(hand_id: str, key: str):
    return COLORS["truth"] if key == keys.state_object_pose_truth(hand_id) else COLORS["tracked"]


def known_object(*names) -> str | None:
    for n in names:
        if isinstance(n, str) and n in OBJECTS:
            return n
    return None


def ghost_ops(base_path: str, poses, name: str, color) -> list:
    """Translucent copies of the object at ``poses`` under ``base_path/<i>`` (old ones cleared)."""
    ops = [_log_op(base_path, rr.Clear(recursive=True))]
    for i, p in enumerate(poses):
        path = f"{base_path}/{i}"
        ops += [pose_transform(path, p), shape_op(f"{path}/shape", name, color)]
    return ops


# ------------------------------------------------------------------ blueprint
def blueprint(hand_id: str = keys.DEFAULT_HAND) -> rrb.Blueprint:
    """The layout a recording opens with: the 3-D scene; joint positions by finger; errors and
    progress; the text logs."""
    rollers = f"/rg/{hand_id}/state/rollers"
    progress = f"/rg/{hand_id}/event/controller/progress"
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="hand and object", origin="/",
                              contents=["/scene/**", f"/rg/{hand_id}/state/**", f"/rg/{hand_id}/event/**",
                                        f"- /rg/{hand_id}/state/rollers/**", f"- /rg/{hand_id}/state/**/pos_m"]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="joint positions (rad; palm m)", origin=f"{rollers}/position"),
                rrb.TimeSeriesView(name="commands", origin=f"/rg/{hand_id}/cmd/joints/position"),
                rrb.TimeSeriesView(name="errors to the goal", contents=[f"{progress}/pos_error_m", f"{progress}/orientation_error"]),
                rrb.TextLogView(name="log", origin=f"/rg/{hand_id}/event"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="stamp", play_state="following"),  # live: the newest data; a file: its end
        collapse_panels=True,
    )
