"""``rg-tracker tags``: print an object's tags (or the palm tag, or a ChArUco board) at true size.

Each tag is drawn with its white quiet zone, its id, the face it goes on and an arrow along
the tag's x axis (which object axis that is: see the layout in ``rg_common/data/tag_layout.json``);
glue the tag centred on the face, the arrow along the named axis. Output PNG (with its DPI
stored, so a print at 100 % is true size) or PDF (page size = A4 at that DPI).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from rg_common.objects import OBJECT_NAMES
from rg_common.tags import QUIET_CELLS, TAG_CELLS, Tag, load_layout

A4_MM = (210.0, 297.0)
MARGIN_MM = 12.0
GAP_MM = 8.0
LABEL_MM = 10.0
CHARUCO_SQUARES = (7, 5)
CHARUCO_SQUARE_M = 0.025
CHARUCO_MARKER_M = 0.018
CHARUCO_DICT = cv2.aruco.DICT_5X5_100
"""The calibration board uses another dictionary than the tags, so it is never mistaken for a tag."""


def _mm(px_per_mm: float, v: float) -> int:
    return int(round(v * px_per_mm))


def tag_image(tag: Tag, px_per_mm: float) -> np.ndarray:
    """The tag with its quiet zone at true size: one pixel per cell scaled by nearest neighbour to
    the exact size (cells differ by at most a pixel; the square's side is exact to a pixel)."""
    cells = TAG_CELLS + 2 * QUIET_CELLS
    side_px = _mm(px_per_mm, tag.size_m * 1e3 * cells / TAG_CELLS)
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    inner = cv2.aruco.generateImageMarker(d, tag.id, TAG_CELLS)
    img = cv2.copyMakeBorder(inner, QUIET_CELLS, QUIET_CELLS, QUIET_CELLS, QUIET_CELLS, cv2.BORDER_CONSTANT, value=255)
    img = cv2.resize(img, (side_px, side_px), interpolation=cv2.INTER_NEAREST)
    return cv2.rectangle(img, (0, 0), (side_px - 1, side_px - 1), 200, 1)  # cutting line


def sheet(tags: list[Tag], dpi: float, title: str) -> np.ndarray:
    ppm = dpi / 25.4
    W, H = _mm(ppm, A4_MM[0]), _mm(ppm, A4_MM[1])
    page = np.full((H, W), 255, np.uint8)
    cv2.putText(page, title, (_mm(ppm, MARGIN_MM), _mm(ppm, MARGIN_MM)), cv2.FONT_HERSHEY_SIMPLEX, ppm * 0.18, 0, max(1, int(ppm * 0.2)))
    x, y = _mm(ppm, MARGIN_MM), _mm(ppm, MARGIN_MM + LABEL_MM)
    row_h = 0
    for t in tags:
        img = tag_image(t, ppm)
        s = img.shape[0]
        if x + s > W - _mm(ppm, MARGIN_MM):
            x, y = _mm(ppm, MARGIN_MM), y + row_h + _mm(ppm, GAP_MM + LABEL_MM)
            row_h = 0
        if y + s > H:
            raise ValueError("tags do not fit on one page")
        page[y:y + s, x:x + s] = img
        R = t.pose.matrix()[:3, :3]
        xaxis = "xyz"[int(np.argmax(np.abs(R[:, 0])))]
        sign = "+" if R[int(np.argmax(np.abs(R[:, 0]))), 0] > 0 else "-"
        label = f"id {t.id}  face {t.face}  {t.size_m * 1e3:.0f} mm  -> = {sign}{xaxis}"
        cv2.putText(page, label, (x, y + s + _mm(ppm, 4.5)), cv2.FONT_HERSHEY_SIMPLEX, ppm * 0.09, 0, max(1, int(ppm * 0.1)))
        cv2.arrowedLine(page, (x + s // 2 - s // 6, y + s + _mm(ppm, 8.0)), (x + s // 2 + s // 6, y + s + _mm(ppm, 8.0)), 0,
                        max(1, int(ppm * 0.2)), tipLength=0.2)
        x += s + _mm(ppm, GAP_MM)
        row_h = max(row_h, s)
    return page


def charuco_board() -> cv2.aruco.CharucoBoard:
    return cv2.aruco.CharucoBoard(CHARUCO_SQUARES, CHARUCO_SQUARE_M, CHARUCO_MARKER_M,
                                  cv2.aruco.getPredefinedDictionary(CHARUCO_DICT))


def board_sheet(dpi: float) -> np.ndarray:
    ppm = dpi / 25.4
    b = charuco_board()
    w = _mm(ppm, CHARUCO_SQUARES[0] * CHARUCO_SQUARE_M * 1e3)
    h = _mm(ppm, CHARUCO_SQUARES[1] * CHARUCO_SQUARE_M * 1e3)
    img = b.generateImage((w, h), marginSize=0)
    W, H = _mm(ppm, A4_MM[1]), _mm(ppm, A4_MM[0])  # landscape
    page = np.full((H, W), 255, np.uint8)
    y0, x0 = (H - h) // 2, (W - w) // 2
    page[y0:y0 + h, x0:x0 + w] = img
    return page


def save(page: np.ndarray, out: Path, dpi: float) -> None:
    im = Image.fromarray(page)
    if out.suffix.lower() == ".pdf":
        im.save(out, "PDF", resolution=dpi)
    else:
        im.save(out, dpi=(dpi, dpi))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg-tracker tags", description=__doc__.split("\n\n")[0])
    p.add_argument("--object", choices=(*OBJECT_NAMES, "palm"), default="cube", help="whose tags (palm: the extrinsics tag)")
    p.add_argument("--board", action="store_true", help="print the ChArUco calibration board instead")
    p.add_argument("--out", type=Path, required=True, help="output .pdf or .png")
    p.add_argument("--dpi", type=float, default=300.0)
    a = p.parse_args(argv)
    if a.board:
        page = board_sheet(a.dpi)
    else:
        layout = load_layout()
        tags = list(layout.palm) if a.object == "palm" else list(layout.objects[a.object].tags)
        page = sheet(tags, a.dpi, f"Roller Grasper V3 tags: {a.object} (AprilTag 36h11, print at 100 %)")
    save(page, a.out, a.dpi)
    print(f"wrote {a.out} ({page.shape[1]} x {page.shape[0]} px at {a.dpi:g} dpi)")
    return 0
