"""The simulated overhead camera: images of the scene with the tags on the object.

Rendering is done with OpenCV, not MuJoCo's OpenGL renderer: MuJoCo's offscreen rendering
needs the system's EGL or OSMesa libraries, which a fresh machine after ``uv sync`` does not
have, while this needs nothing but the opencv wheel. What is drawn: the object's convex parts
(flat-shaded hull facets, back faces culled), the AprilTags of ``rg_common.tags`` warped onto
their faces (with their white quiet zone), the four rollers (shaded discs) and the finger
links (thick lines) that occlude them, the hand's base plate with the palm tag, painted far to
near; then the optics and the sensor: a Gaussian blur (``blur_sigma_px``), shot-like noise
(``noise_sigma``) and JPEG compression (``jpeg_quality``).

Pure: a scene snapshot and a seeded generator in, an image out (``TagRenderer.render``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from rg_common import hand
from rg_common.camera import CameraSetup
from rg_common.geometry import Pose, quat_to_matrix
from rg_common.object_geometry import object_model
from rg_common.tags import QUIET_CELLS, TAG_CELLS, Tag, load_layout

TEXTURE_PX_PER_CELL = 12
LIGHT_DIR = np.array([0.3, -0.5, 1.0]) / np.linalg.norm([0.3, -0.5, 1.0])
AMBIENT = 0.45
OBJECT_RGB = (205, 200, 190)
BASE_PLATE_HALF_M = 0.11
BASE_PLATE_RGB = (70, 70, 75)
ROLLER_RGB = (40, 110, 215)  # BGR: orange silicone
LINK_RGB = (95, 90, 90)
LINK_RADIUS_M = 0.008


@dataclass(frozen=True)
class RenderConfig:
    blur_sigma_px: float = 0.6
    noise_sigma: float = 2.0
    """Standard deviation of the additive pixel noise, in 8-bit grey levels."""
    jpeg_quality: int = 90


@dataclass(frozen=True)
class Scene:
    """What the camera sees at one exposure (grasp frame)."""

    object_pose: Pose
    spheres: tuple[tuple[np.ndarray, float], ...] = ()
    """(centre, radius): the rollers."""
    capsules: tuple[tuple[np.ndarray, np.ndarray, float], ...] = ()
    """(end a, end b, radius): the finger links."""


def tag_texture(family_dict, tag_id: int, px_per_cell: int = TEXTURE_PX_PER_CELL) -> np.ndarray:
    """The tag with its quiet zone as a grey image (black square of TAG_CELLS cells)."""
    inner = cv2.aruco.generateImageMarker(family_dict, tag_id, TAG_CELLS * px_per_cell)
    q = QUIET_CELLS * px_per_cell
    return cv2.copyMakeBorder(inner, q, q, q, q, cv2.BORDER_CONSTANT, value=255)


def _quiet_corners(tag: Tag) -> np.ndarray:
    """Corners of the tag's white square (quiet zone included), tag corner order, tag's parent frame."""
    h = tag.size_m / 2 * (TAG_CELLS + 2 * QUIET_CELLS) / TAG_CELLS
    local = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    return tag.pose.transform_points(local)


@dataclass
class _Part:
    tris: np.ndarray  # t x 3 x 3, object frame
    normals: np.ndarray  # t x 3
    centre: np.ndarray
    tags: list[Tag] = field(default_factory=list)


class TagRenderer:
    def __init__(self, object_name: str, setup: CameraSetup, cfg: RenderConfig = RenderConfig()):
        self.setup = setup
        self.cfg = cfg
        self.object_name = object_name
        self.dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        layout = load_layout()
        tags = layout.objects[object_name].tags
        self.palm_tags = layout.palm
        self.parts: list[_Part] = []
        model = object_model(object_name)
        for part in model.parts:
            hull = part.hull()
            tris = hull.points[hull.simplices]
            self.parts.append(_Part(tris, hull.equations[:, :3].copy(), np.asarray(part.centre_m)))
        for t in tags:  # each tag goes with the part whose face it lies on
            c = t.pose.position
            dists = [float(np.min(np.abs(np.einsum("ij,ij->i", p.tris[:, 0] - c, p.normals)))) for p in self.parts]
            self.parts[int(np.argmin(dists))].tags.append(t)
        self.textures = {t.id: tag_texture(self.dictionary, t.id) for t in (*tags, *self.palm_tags)}
        R = quat_to_matrix(setup.camera_pose.quat)
        self._R, self._p = R, setup.camera_pose.position
        self._K = setup.intrinsics
        self._noise: np.ndarray | None = None

    # ------------------------------------------------------------ geometry helpers
    def _cam(self, pts: np.ndarray) -> np.ndarray:
        return (np.asarray(pts, dtype=float) - self._p) @ self._R

    def _px(self, pc: np.ndarray) -> np.ndarray:
        k = self._K
        return np.column_stack([k.fx * pc[:, 0] / pc[:, 2] + k.cx, k.fy * pc[:, 1] / pc[:, 2] + k.cy])

    def _shade(self, normal_grasp: np.ndarray) -> float:
        return AMBIENT + (1 - AMBIENT) * max(0.0, float(normal_grasp @ LIGHT_DIR))

    def _warp_tag(self, img: np.ndarray, tag: Tag, parent: Pose, shade: float) -> None:
        corners = parent.transform_points(_quiet_corners(tag))
        pc = self._cam(corners)
        if np.any(pc[:, 2] <= 1e-3):
            return
        dst = self._px(pc).astype(np.float32)
        tex = self.textures[tag.id]
        n = tex.shape[0]
        src = np.array([[0, 0], [n, 0], [n, n], [0, n]], dtype=np.float32) - 0.5
        x0, y0 = np.floor(dst.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(dst.max(axis=0)).astype(int) + 2
        H_, W_ = img.shape[:2]
        x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, W_), min(y1, H_)
        if x1c <= x0c or y1c <= y0c:
            return
        H = cv2.getPerspectiveTransform(src, dst - np.array([x0c, y0c], dtype=np.float32))
        size = (x1c - x0c, y1c - y0c)
        warped = cv2.warpPerspective(tex.astype(np.float32), H, size, flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpPerspective(np.ones_like(tex, dtype=np.float32), H, size, flags=cv2.INTER_LINEAR, borderValue=0)
        roi = img[y0c:y1c, x0c:x1c]
        val = (warped * shade)[..., None]
        roi[:] = roi * (1 - mask[..., None]) + val * mask[..., None]

    # ------------------------------------------------------------ drawing
    def _draw_part(self, img: np.ndarray, part: _Part, pose: Pose) -> None:
        R = quat_to_matrix(pose.quat)
        tris = part.tris.reshape(-1, 3) @ R.T + pose.position
        normals = part.normals @ R.T
        pc = self._cam(tris).reshape(-1, 3, 3)
        centres_c = pc.mean(axis=1)
        facing = np.einsum("ij,ij->i", normals @ self._R, centres_c) < 0
        px = self._px(pc.reshape(-1, 3)).reshape(-1, 3, 2)
        base = np.array(OBJECT_RGB, dtype=float)
        for i in np.flatnonzero(facing):
            cv2.fillConvexPoly(img, np.round(px[i] * 16).astype(np.int32), (base * self._shade(normals[i])).tolist(),
                               lineType=cv2.LINE_8, shift=4)
        for t in part.tags:
            n = R @ quat_to_matrix(t.pose.quat)[:, 2]
            c = pose.position + R @ t.pose.position
            if n @ (self._p - c) > 0:
                self._warp_tag(img, t, pose, self._shade(n))

    def _draw_sphere(self, img: np.ndarray, centre: np.ndarray, radius: float) -> None:
        pc = self._cam(centre[None])[0]
        if pc[2] <= radius:
            return
        uv = self._px(pc[None])[0]
        r_px = self._K.fx * radius / np.sqrt(max(pc[2] ** 2 - radius ** 2, 1e-9))
        cv2.circle(img, tuple(np.round(uv * 16).astype(int)), int(round(r_px * 16)), ROLLER_RGB, -1, cv2.LINE_AA, 4)
        hl = uv + np.array([-0.3, -0.35]) * r_px  # a highlight, so the roller looks round
        cv2.circle(img, tuple(np.round(hl * 16).astype(int)), int(round(0.25 * r_px * 16)),
                   tuple(min(255, c + 60) for c in ROLLER_RGB), -1, cv2.LINE_AA, 4)

    def _draw_capsule(self, img: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> None:
        pc = self._cam(np.stack([a, b]))
        if np.any(pc[:, 2] <= radius):
            return
        uv = self._px(pc)
        w = max(1, int(round(2 * self._K.fx * radius / pc[:, 2].mean())))
        cv2.line(img, tuple(np.round(uv[0]).astype(int)), tuple(np.round(uv[1]).astype(int)), LINK_RGB, w, cv2.LINE_AA)

    def _draw_base(self, img: np.ndarray) -> None:
        h, z = BASE_PLATE_HALF_M, hand.PALM_BASE_Z_M
        quad = np.array([[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]])
        pc = self._cam(quad)
        if np.any(pc[:, 2] <= 0):
            return
        cv2.fillConvexPoly(img, np.round(self._px(pc) * 16).astype(np.int32), BASE_PLATE_RGB, cv2.LINE_AA, 4)
        for t in self.palm_tags:
            self._warp_tag(img, t, Pose.identity(), self._shade(np.array([0.0, 0.0, 1.0])))

    def render_clean(self, scene: Scene) -> np.ndarray:
        """The image before blur, noise and compression (float32 BGR, 0..255)."""
        k = self._K
        rows = np.linspace(1.0, 0.8, k.height, dtype=np.float32)[:, None, None]
        img = np.ones((k.height, k.width, 3), np.float32) * 150 * rows
        self._draw_base(img)
        items: list[tuple[float, int, object]] = []
        R = quat_to_matrix(scene.object_pose.quat)
        for i, part in enumerate(self.parts):
            c = scene.object_pose.position + R @ part.centre
            items.append((float(self._cam(c[None])[0, 2]), 0, part))
        for c, r in scene.spheres:
            items.append((float(self._cam(np.asarray(c)[None])[0, 2]), 1, (np.asarray(c), r)))
        for a, b, r in scene.capsules:
            items.append((float(self._cam(0.5 * (np.asarray(a) + np.asarray(b)))[None][0, 2]), 2, (np.asarray(a), np.asarray(b), r)))
        items.sort(key=lambda it: -it[0])
        for _, kind, what in items:
            if kind == 0:
                self._draw_part(img, what, scene.object_pose)  # type: ignore[arg-type]
            elif kind == 1:
                self._draw_sphere(img, *what)  # type: ignore[misc]
            else:
                self._draw_capsule(img, *what)  # type: ignore[misc]
        return img

    def render(self, scene: Scene, rng: np.random.Generator) -> np.ndarray:
        """The image as the camera delivers it before compression (uint8 BGR)."""
        img = self.render_clean(scene)
        if self.cfg.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.cfg.blur_sigma_px)
        if self.cfg.noise_sigma > 0:  # a random window of a noise field drawn once (drawing 400k normals per frame costs 10 ms)
            h, w = img.shape[:2]
            if self._noise is None:
                self._noise = rng.normal(0.0, self.cfg.noise_sigma, size=(2 * h, 2 * w)).astype(np.float32)
            y, x = rng.integers(0, h), rng.integers(0, w)
            img = img + self._noise[y:y + h, x:x + w, None]
        return np.clip(img + 0.5, 0, 255).astype(np.uint8)

    def jpeg(self, scene: Scene, rng: np.random.Generator) -> bytes:
        ok, buf = cv2.imencode(".jpg", self.render(scene, rng), [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        return buf.tobytes()


def scene_of(sim) -> Scene:
    """The scene of a :class:`rg_sim.sim.HandSim` right now."""
    m, d = sim.model, sim.data
    spheres = tuple((d.geom_xpos[g].copy(), float(m.geom_size[g][0])) for g in sim.roller_geoms)
    caps = []
    for f in hand.FINGERS:
        a = d.xpos[m.body(f"{f.name}_finger").id].copy()
        b = d.xpos[m.body(f"{f.name}_steer").id].copy()
        caps.append((a, b, LINK_RADIUS_M))
    return Scene(sim.object_pose(), spheres, tuple(caps))
