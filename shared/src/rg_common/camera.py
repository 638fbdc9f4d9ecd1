"""Pinhole camera model shared by the simulated camera (rg_sim) and the tracker (rg_tracker).

``Intrinsics``: image size, focal lengths and principal point in pixels, OpenCV's distortion
coefficients (k1, k2, p1, p2, k3). ``camera_pose``: the camera frame in the grasp frame as a
:class:`~rg_common.geometry.Pose` (OpenCV camera axes: x right, y down, z forward). Both are
stored as JSON files (the calibration commands write them; ``data/sim_camera.json`` is the
simulated overhead camera, placed like the paper's RealSense above the hand).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .geometry import Pose, quat_from_matrix, quat_to_matrix

DATA_DIR = Path(__file__).resolve().parent / "data"
SIM_CAMERA_FILE = DATA_DIR / "sim_camera.json"


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        vals = (self.fx, self.fy, self.cx, self.cy, *self.dist)
        if not (self.width > 0 and self.height > 0 and all(math.isfinite(v) for v in vals) and self.fx > 0 and self.fy > 0):
            raise ValueError(f"invalid intrinsics {self}")

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def dist_array(self) -> np.ndarray:
        return np.asarray(self.dist, dtype=float)

    @staticmethod
    def from_fov(width: int, height: int, hfov_deg: float) -> "Intrinsics":
        f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
        return Intrinsics(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "dist": list(self.dist)}

    @staticmethod
    def from_dict(d: dict) -> "Intrinsics":
        return Intrinsics(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]),
                          tuple(float(x) for x in d.get("dist", (0.0,) * 5)))


def look_at(position_m, target_m=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> Pose:
    """Camera pose (OpenCV axes) at ``position_m`` looking at ``target_m``, image up ~ ``up``."""
    p = np.asarray(position_m, dtype=float)
    z = np.asarray(target_m, dtype=float) - p
    z /= np.linalg.norm(z)
    u = np.asarray(up, dtype=float)
    y = -(u - u.dot(z) * z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return Pose.of(p, quat_from_matrix(np.column_stack([x, y, z])))


@dataclass(frozen=True)
class CameraSetup:
    """One calibrated camera: intrinsics and the camera's pose in the grasp frame."""

    intrinsics: Intrinsics
    camera_pose: Pose
    """Camera frame in the grasp frame (camera -> grasp)."""
    source: str = field(default="", compare=False)

    def project(self, points_grasp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinhole projection without distortion: (n x 2 pixels, n depths in m)."""
        R = quat_to_matrix(self.camera_pose.quat)
        pc = (np.asarray(points_grasp, dtype=float) - self.camera_pose.position) @ R
        k = self.intrinsics
        z = pc[:, 2]
        uv = np.column_stack([k.fx * pc[:, 0] / z + k.cx, k.fy * pc[:, 1] / z + k.cy])
        return uv, z

    def to_dict(self) -> dict:
        return {"intrinsics": self.intrinsics.to_dict(), "camera_pose": self.camera_pose.to_dict()}

    @staticmethod
    def from_dict(d: dict, source: str = "") -> "CameraSetup":
        p = d["camera_pose"]
        return CameraSetup(Intrinsics.from_dict(d["intrinsics"]), Pose.of(p["pos_m"], p["quat_wxyz"]), source)


def load_intrinsics(path: str | Path) -> Intrinsics:
    d = json.loads(Path(path).read_text())
    return Intrinsics.from_dict(d.get("intrinsics", d))


def load_camera_pose(path: str | Path) -> Pose:
    d = json.loads(Path(path).read_text())
    p = d.get("camera_pose", d)
    return Pose.of(p["pos_m"], p["quat_wxyz"])


def load_setup(path: str | Path = SIM_CAMERA_FILE) -> CameraSetup:
    return CameraSetup.from_dict(json.loads(Path(path).read_text()), str(path))


def save_json(path: str | Path, data: dict) -> None:
    Path(path).write_text(json.dumps(data, indent=2) + "\n")


# ------------------------------------------------------------------ the simulated camera
SIM_IMAGE_SIZE = (848, 480)
"""RealSense D4xx stream size used by the simulated camera."""
SIM_HFOV_DEG = 69.0
"""RealSense D435 colour stream's horizontal field of view."""
SIM_CAMERA_POSITION_M = (0.0, -0.16, 0.30)
"""Above the hand, 62 deg above the horizon on the side between fingers B and C (the paper's
overhead camera looks down on the hand; tilting it shows a side face besides the top one)."""


def sim_setup() -> CameraSetup:
    return CameraSetup(Intrinsics.from_fov(*SIM_IMAGE_SIZE, SIM_HFOV_DEG), look_at(SIM_CAMERA_POSITION_M), "sim")

