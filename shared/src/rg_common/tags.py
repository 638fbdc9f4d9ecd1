"""Where the AprilTags sit: one tag per flat outer face of each known object, and the palm tag.

The layout is derived from :mod:`rg_common.object_geometry` (:func:`derive_layout`) and stored
as data (``data/tag_layout.json``, written by ``python -m rg_common.tags write``; ``check``
fails when the file no longer matches the geometry). The simulated camera textures these tags
on the object, the tracker solves the object's pose from them, and ``rg-tracker tags`` prints
them at true size for the real objects.

Tag frame (as OpenCV's ArUco/AprilTag corner order expects): origin at the tag centre, z the
face's outward normal, x to the right and y up as the printed tag is seen from outside; the
corners of the black square are (-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2)
(top-left, top-right, bottom-right, bottom-left), ``s`` = ``size_m``.

Sizing: a tag needs a white quiet zone of one cell around its 8 x 8-cell black square
(AprilTag 36h11: 6 x 6 data cells and a black border), so a flat face of side ``w`` carries a
black square of ``w * 8 / 10`` rounded down to the millimetre.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from .geometry import Pose, quat_from_matrix
from .hand import PALM_BASE_Z_M
from .object_geometry import object_model
from .objects import OBJECT_NAMES

FAMILY = "apriltag_36h11"
FAMILY_SIZE = 587
"""Number of distinct AprilTag 36h11 ids."""
TAG_CELLS = 8
"""Cells across the black square (6 data cells + a one-cell black border)."""
QUIET_CELLS = 1
"""White cells around the black square."""
MIN_TAG_SIZE_M = 0.015
SIZE_STEP_M = 0.001
IDS_PER_OBJECT = 8
PALM_TAG_IDS = (500, 501, 502)
PALM_TAG_SIZE_M = 0.040
PALM_TAG_RADIUS_M = 0.085
PALM_TAG_ANGLES_DEG = (-90.0, 30.0, 150.0)
"""On the hand's base plate, facing up (+z), between the fingers (finger A's base lies at 90 deg)
and outside their bases, seen by the overhead camera: one tag alone fixes the camera's tilt
poorly (a 30 mm tag seen from 0.45 m put the camera 29 mm off), three spread over 15 cm do not."""
FACE_TOL_M = 1e-6
COVER_SAMPLES = 9
LAYOUT_FILE = Path(__file__).resolve().parent / "data" / "tag_layout.json"
SIDES = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))
SIDE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class Tag:
    id: int
    face: str
    """Which side of the object ("+x", ...) or "palm"."""
    size_m: float
    """Side of the black square."""
    pose: Pose
    """Tag frame in the object frame (the grasp frame for the palm tag)."""

    def corners(self) -> np.ndarray:
        """The black square's corners (4 x 3) in the object frame, OpenCV's corner order."""
        h = self.size_m / 2
        local = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
        return self.pose.transform_points(local)

    def to_dict(self) -> dict:
        return {"id": self.id, "face": self.face, "size_m": self.size_m, **self.pose.to_dict()}

    @staticmethod
    def from_dict(d: dict) -> "Tag":
        return Tag(int(d["id"]), str(d["face"]), float(d["size_m"]), Pose.of(d["pos_m"], d["quat_wxyz"]))


@dataclass(frozen=True)
class ObjectTags:
    object: str
    tags: tuple[Tag, ...]
    imu_pose: Pose
    """The embedded IMU's frame in the object frame (nominal: at the centre, axes aligned)."""

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(t.id for t in self.tags)

    def by_id(self) -> dict[int, Tag]:
        return {t.id: t for t in self.tags}


@dataclass(frozen=True)
class TagLayout:
    family: str
    objects: dict[str, ObjectTags]
    palm: tuple[Tag, ...]
    """The extrinsics tags on the base plate (poses in the grasp frame)."""

    def palm_by_id(self) -> dict[int, Tag]:
        return {t.id: t for t in self.palm}

    def to_dict(self) -> dict:
        return {
            "family": self.family, "tag_cells": TAG_CELLS, "quiet_cells": QUIET_CELLS,
            "palm_tags": [t.to_dict() for t in self.palm],
            "objects": {n: {"imu_pose": o.imu_pose.to_dict(), "tags": [t.to_dict() for t in o.tags]}
                        for n, o in self.objects.items()},
        }

    @staticmethod
    def from_dict(d: dict) -> "TagLayout":
        objs = {}
        for name, o in d["objects"].items():
            ip = o["imu_pose"]
            objs[name] = ObjectTags(name, tuple(Tag.from_dict(t) for t in o["tags"]), Pose.of(ip["pos_m"], ip["quat_wxyz"]))
        return TagLayout(str(d["family"]), objs, tuple(Tag.from_dict(t) for t in d["palm_tags"]))


def _tag_frame(axis: int, sign: int) -> np.ndarray:
    """Rotation of a tag on side (axis, sign): z outward, x along the first other object axis."""
    z = np.zeros(3)
    z[axis] = sign
    x = np.zeros(3)
    x[(axis + 1) % 3 if axis != 0 else 1] = 1.0
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _side_tag(name: str, side: int) -> tuple[float, np.ndarray] | None:
    """(size, centre) of the largest tag that fits on one flat face of that side, or None."""
    model = object_model(name)
    lo, hi = model.bounds_m()
    axis, sign = SIDES[side]
    plane = hi[axis] if sign > 0 else lo[axis]
    u, v = [a for a in range(3) if a != axis]
    best: tuple[float, np.ndarray] | None = None
    for k, part in enumerate(model.parts):
        c, h = np.asarray(part.centre_m), np.asarray(part.half_m)
        if abs(c[axis] + sign * h[axis] - plane) > FACE_TOL_M:
            continue
        flat = 2 * (h - part.round_m)  # the flat rectangle of this face
        width = min(flat[u], flat[v])
        size = math.floor(width * TAG_CELLS / (TAG_CELLS + 2 * QUIET_CELLS) / SIZE_STEP_M + 1e-9) * SIZE_STEP_M
        if size < MIN_TAG_SIZE_M:
            continue
        centre = c.copy()
        centre[axis] = plane
        # the tag with its quiet zone must not be covered by another part
        half = size * (TAG_CELLS + 2 * QUIET_CELLS) / TAG_CELLS / 2
        g = np.linspace(-half, half, COVER_SAMPLES)
        pts = np.array([[0.0, 0.0, 0.0]] * (COVER_SAMPLES * COVER_SAMPLES))
        pts[:, u], pts[:, v] = np.repeat(g, COVER_SAMPLES), np.tile(g, COVER_SAMPLES)
        pts = pts + centre
        pts[:, axis] = plane + sign * 1e-4
        if model.inside(pts, exclude=k).any():
            continue
        if best is None or size > best[0]:
            best = (round(size, 6), centre)
    return best


def derive_layout() -> TagLayout:
    objects = {}
    for i, name in enumerate(OBJECT_NAMES):
        tags = []
        for side in range(len(SIDES)):
            got = _side_tag(name, side)
            if got is None:
                continue
            size, centre = got
            R = _tag_frame(*SIDES[side])
            tags.append(Tag(i * IDS_PER_OBJECT + side, SIDE_NAMES[side], size,
                            Pose.of(np.round(centre, 9), quat_from_matrix(R))))
        objects[name] = ObjectTags(name, tuple(tags), Pose.identity())
    palm = []
    for tag_id, a in zip(PALM_TAG_IDS, PALM_TAG_ANGLES_DEG):
        r = math.radians(a)
        pos = (round(PALM_TAG_RADIUS_M * math.cos(r), 9), round(PALM_TAG_RADIUS_M * math.sin(r), 9), PALM_BASE_Z_M)
        palm.append(Tag(tag_id, "palm", PALM_TAG_SIZE_M, Pose.of(pos, (1.0, 0.0, 0.0, 0.0))))
    return TagLayout(FAMILY, objects, tuple(palm))


@cache
def load_layout(path: str | None = None) -> TagLayout:
    """The stored layout (``data/tag_layout.json`` unless ``path`` is given)."""
    return TagLayout.from_dict(json.loads(Path(path or LAYOUT_FILE).read_text()))


def object_tags(name: str) -> ObjectTags:
    return load_layout().objects[name]


def layout_text(layout: TagLayout) -> str:
    return json.dumps(layout.to_dict(), indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rg_common.tags", description="Write or check the stored tag layout")
    p.add_argument("action", choices=("write", "check", "show"))
    a = p.parse_args(argv)
    text = layout_text(derive_layout())
    if a.action == "write":
        LAYOUT_FILE.write_text(text)
        print("wrote", LAYOUT_FILE)
    elif a.action == "check":
        if LAYOUT_FILE.read_text() != text:
            print(f"{LAYOUT_FILE} is stale: run python -m rg_common.tags write", file=sys.stderr)
            return 1
    else:
        for name, o in derive_layout().objects.items():
            print(name, [(t.id, t.face, round(t.size_m * 1e3)) for t in o.tags])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
