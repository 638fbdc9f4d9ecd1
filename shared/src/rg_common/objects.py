"""Known objects of the contract, with the facts sheet's sizes (their shapes: ``rg_common.object_geometry``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ObjectInfo:
    name: str
    paper_label: str | None
    """A-E in the paper's experiments (None for rectangular2)."""
    size_m: tuple[float, float, float]
    """Bounding box in the object frame (x, y, z)."""
    role: str
    """"train" or "test" (never used for training)."""


OBJECTS: dict[str, ObjectInfo] = {
    o.name: o
    for o in (
        ObjectInfo("cube", "A", (0.068, 0.068, 0.068), "train"),
        ObjectInfo("cube_w_opening", "B", (0.068, 0.068, 0.068), "train"),
        ObjectInfo("mug", "C", (0.068, 0.090, 0.076), "train"),
        ObjectInfo("rectangular", "D", (0.080, 0.100, 0.060), "train"),
        ObjectInfo("rectangular2", None, (0.065, 0.068, 0.136), "train"),
        ObjectInfo("prism_w_handle", "E", (0.069, 0.092, 0.083), "test"),
    )
}
OBJECT_NAMES: tuple[str, ...] = tuple(OBJECTS)
TRAINING_OBJECTS: tuple[str, ...] = tuple(n for n, o in OBJECTS.items() if o.role == "train")
