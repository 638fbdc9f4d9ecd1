"""Tag layout: derived from the geometry, stored as data, round trips; printed at true size."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from PIL import Image

from rg_common import tags as T
from rg_common.geometry import quat_to_matrix
from rg_common.object_geometry import object_model
from rg_common.objects import OBJECT_NAMES


def test_stored_layout_is_what_the_geometry_gives():
    assert T.LAYOUT_FILE.read_text() == T.layout_text(T.derive_layout()), "run python -m rg_common.tags write"
    assert T.main(["check"]) == 0


def test_layout_round_trips_through_its_dict_and_json():
    lay = T.derive_layout()
    again = T.TagLayout.from_dict(json.loads(json.dumps(lay.to_dict())))
    assert again == lay
    assert T.load_layout() == lay


def test_ids_are_unique_across_objects_and_in_the_family():
    lay = T.load_layout()
    ids = [t.id for o in lay.objects.values() for t in o.tags] + [t.id for t in lay.palm]
    assert len(ids) == len(set(ids))
    assert all(0 <= i < T.FAMILY_SIZE for i in ids)


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_tags_lie_flat_on_outer_faces_facing_out(name):
    o = T.load_layout().objects[name]
    model = object_model(name)
    lo, hi = model.bounds_m()
    assert len(o.tags) >= 4, "every object shows a tag from any side but one or two"
    for t in o.tags:
        R = quat_to_matrix(t.pose.quat)
        assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) > 0
        n = R[:, 2]
        axis = int(np.argmax(np.abs(n)))
        assert abs(abs(n[axis]) - 1) < 1e-12
        plane = hi[axis] if n[axis] > 0 else lo[axis]
        c = t.corners()
        assert np.allclose(c[:, axis], plane)  # on the face
        # the quiet zone too lies on the object (just inside), and nothing covers it
        h = t.size_m / 2 * (T.TAG_CELLS + 2 * T.QUIET_CELLS) / T.TAG_CELLS
        q = t.pose.transform_points(np.array([[sx * h, sy * h, 0.0] for sx in (-0.999, 0.999) for sy in (-0.999, 0.999)]))
        assert model.inside(q - 1e-4 * n, tol_m=1e-6).all()
        assert not model.inside(q + 1e-4 * n, tol_m=0.0).any()
        # corner order: top-left, top-right, bottom-right, bottom-left seen from outside
        assert np.allclose(np.cross(c[1] - c[0], c[3] - c[0]) / t.size_m ** 2, -n)


def test_cube_carries_six_41_mm_tags():
    o = T.object_tags("cube")
    assert sorted(t.face for t in o.tags) == sorted(T.SIDE_NAMES)
    assert {t.size_m for t in o.tags} == {0.041}


def test_tag_sheet_prints_at_true_size(tmp_path):
    from rg_tracker.__main__ import main

    out = tmp_path / "tags.png"
    assert main(["tags", "--object", "cube", "--out", str(out), "--dpi", "200"]) == 0
    im = Image.open(out)
    assert im.info["dpi"] == pytest.approx((200, 200), abs=0.01)
    assert im.size == (round(210 / 25.4 * 200), round(297 / 25.4 * 200))
    from rg_tracker.tagsheet import tag_image

    img = tag_image(T.object_tags("cube").tags[0], 200 / 25.4)
    dark = np.argwhere(img < 128)
    assert dark.max(axis=0) - dark.min(axis=0) + 1 == pytest.approx([41 / 25.4 * 200] * 2, abs=1.0)
    d = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    _, ids, _ = d.detectMarkers(np.asarray(im))
    assert sorted(ids.ravel().tolist()) == sorted(T.object_tags("cube").ids)
    assert main(["tags", "--object", "cube", "--out", str(tmp_path / "tags.pdf")]) == 0
    assert (tmp_path / "tags.pdf").read_bytes().startswith(b"%PDF")
