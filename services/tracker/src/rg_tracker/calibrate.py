"""Camera calibration commands; each writes a JSON file the tracker reads.

``rg-tracker calibrate-intrinsics --images 'calib/*.png' --out intrinsics.json``: the ChArUco
board of ``rg-tracker tags --board`` seen in several images (or ``--camera 0 --frames 25``
grabbed live); ``cv2.calibrateCamera`` on the board's interpolated chessboard corners.

``rg-tracker calibrate-extrinsics --image view.png --intrinsics intrinsics.json --out
extrinsics.json``: the palm tags (ids 500-502 on the hand's base plate, their poses in the grasp
frame in the tag layout) seen by the camera gives the camera's pose in the grasp frame; with several
images (or ``--camera``) the poses are averaged.
"""

from __future__ import annotations

import argparse
import glob
import sys

import cv2
import numpy as np

from rg_common.camera import Intrinsics, load_intrinsics, save_json
from rg_common.geometry import Pose, quat_normalize
from rg_common.tags import load_layout

from .core.pnp import detect, make_detector, solve_object_pose
from .tagsheet import charuco_board

MIN_CHARUCO_CORNERS = 6


def _images(args: argparse.Namespace) -> list[np.ndarray]:
    out = []
    if args.images:
        for f in sorted(glob.glob(args.images)):
            img = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
            if img is None:
                print(f"skipping {f}: not an image", file=sys.stderr)
            else:
                out.append(img)
    elif args.camera is not None:
        cap = cv2.VideoCapture(int(args.camera) if args.camera.isdigit() else args.camera)
        try:
            while len(out) < args.frames:
                ok, img = cap.read()
                if ok:
                    out.append(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img)
        finally:
            cap.release()
    return out


def calibrate_intrinsics(images: list[np.ndarray]) -> tuple[Intrinsics, float]:
    board = charuco_board()
    det = cv2.aruco.CharucoDetector(board)
    obj_pts, img_pts = [], []
    for img in images:
        cc, ci, _, _ = det.detectBoard(img)
        if ci is None or len(ci) < MIN_CHARUCO_CORNERS:
            continue
        o, i = board.matchImagePoints(cc, ci)
        obj_pts.append(o)
        img_pts.append(i)
    if len(obj_pts) < 3:
        raise ValueError(f"the board was found in {len(obj_pts)} images; need at least 3")
    h, w = images[0].shape[:2]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, (w, h), None, None)
    d = tuple(float(x) for x in np.ravel(dist)[:5])
    return Intrinsics(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), d), float(rms)


def calibrate_extrinsics(images: list[np.ndarray], k: Intrinsics) -> tuple[Pose, int]:
    """The camera's pose in the grasp frame from the palm tags (all visible ones jointly, by the
    tracker's own PnP), averaged over the images. Returns (pose, views used)."""
    palm = load_layout().palm_by_id()
    detector = make_detector()
    poses = []
    for img in images:
        tp = solve_object_pose(detect(detector, img), palm, k.matrix(), k.dist_array())
        if tp is not None:
            poses.append(tp.object_in_camera.inverse())  # grasp frame in camera -> camera in grasp frame
    if not poses:
        raise ValueError(f"none of the palm tags {sorted(palm)} seen")
    p = np.mean([x.position for x in poses], axis=0)
    qs = np.array([x.quat if x.quat @ poses[0].quat >= 0 else -x.quat for x in poses])
    return Pose.of(p, quat_normalize(qs.mean(axis=0))), len(poses)


def main_intrinsics(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg-tracker calibrate-intrinsics", description="camera intrinsics from a ChArUco board")
    p.add_argument("--images", help="glob of board images")
    p.add_argument("--camera", help="or grab from this cv2.VideoCapture device")
    p.add_argument("--frames", type=int, default=25)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    k, rms = calibrate_intrinsics(_images(a))
    save_json(a.out, {"intrinsics": k.to_dict(), "rms_px": rms})
    print(f"wrote {a.out}: fx {k.fx:.1f} fy {k.fy:.1f} cx {k.cx:.1f} cy {k.cy:.1f}, RMS {rms:.3f} px")
    return 0


def main_extrinsics(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg-tracker calibrate-extrinsics", description="camera pose in the grasp frame from the palm tag")
    p.add_argument("--images", help="glob of images showing the palm tag")
    p.add_argument("--camera", help="or grab from this cv2.VideoCapture device")
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--intrinsics", required=True, help="JSON from calibrate-intrinsics (or a camera file)")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    pose, n = calibrate_extrinsics(_images(a), load_intrinsics(a.intrinsics))
    save_json(a.out, {"camera_pose": pose.to_dict(), "views": n})
    print(f"wrote {a.out}: camera at {np.round(pose.position, 4).tolist()} m in the grasp frame ({n} views)")
    return 0
