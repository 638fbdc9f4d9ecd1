"""Compare our object point clouds with the authors' clouds by Chamfer distance.

    rg lab chamfer [--data DIR] [--seed 0]

``DIR`` defaults to ``$RG_AUTHORS_CLOUDS``, else the vendored ``data/authors_point_clouds`` of the checkout, else ``../shared/data/authors_point_clouds``
relative to the repository root (the handouts folder beside the checkout). It must hold
``train/*.npy`` and ``test/*.npy`` (N x 3 float64, metres, object frame). Exits with status 2
and a clear message when the folder is missing.

For each cloud we report the symmetric Chamfer distance (mean nearest-neighbour distance one
way plus the other way, halved, in mm) between the authors' cloud and ours (same number of
points, sampled with the given seed), as given and after re-centring both clouds on their
bounding-box centres; the floor set by sampling alone (the Chamfer distance between two
independent samples of our own surface); and the mean and 95th-percentile distance of their
points to our surface (sampled densely), which is not limited by the sampling density.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from rg_common.objects import OBJECT_NAMES

from rg_common.object_geometry import sample_surface

ENV_DATA = "RG_AUTHORS_CLOUDS"
SPLITS = ("train", "test")
DENSE_POINTS = 100_000
"""Our surface is sampled this densely to measure how far their points lie from it."""


def repo_root() -> Path:
    """The checkout's root (the folder holding the workspace pyproject and services/)."""
    here = Path(__file__).resolve()
    for p in here.parents:
        if (p / "services").is_dir() and (p / "pyproject.toml").is_file() and (p / "shared").is_dir():
            return p
    return Path.cwd()


def default_data_dir() -> Path:
    env = os.environ.get(ENV_DATA)
    if env:
        return Path(env)
    vendored = repo_root() / "data" / "authors_point_clouds"
    if vendored.is_dir():
        return vendored
    return repo_root().parent / "shared" / "data" / "authors_point_clouds"


def chamfer_m(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance: (mean_a min_b |a-b| + mean_b min_a |a-b|) / 2."""
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * (float(da.mean()) + float(db.mean()))


def bbox_centre(p: np.ndarray) -> np.ndarray:
    return 0.5 * (p.min(axis=0) + p.max(axis=0))


def compare(data_dir: Path, seed: int = 0) -> list[dict]:
    if not data_dir.is_dir():
        raise FileNotFoundError(
            f"authors' point clouds not found at {data_dir}; set ${ENV_DATA} or place the handouts at "
            "../shared/data/authors_point_clouds relative to the repository root"
        )
    rows = []
    for split in SPLITS:
        for f in sorted((data_dir / split).glob("*.npy")):
            name = f.stem
            if name not in OBJECT_NAMES:
                continue
            theirs = np.load(f)
            ours = sample_surface(name, len(theirs), seed)
            ours2 = sample_surface(name, len(theirs), seed + 1)
            dense = sample_surface(name, DENSE_POINTS, seed + 2)
            d_surf, _ = cKDTree(dense).query(theirs)
            rows.append({
                "split": split,
                "object": name,
                "points": len(theirs),
                "chamfer_mm": 1e3 * chamfer_m(theirs, ours),
                "chamfer_recentred_mm": 1e3 * chamfer_m(theirs - bbox_centre(theirs), ours - bbox_centre(ours)),
                "sampling_floor_mm": 1e3 * chamfer_m(ours, ours2),
                "to_surface_mean_mm": 1e3 * float(d_surf.mean()),
                "to_surface_p95_mm": 1e3 * float(np.percentile(d_surf, 95)),
                "their_bbox_centre_mm": (1e3 * bbox_centre(theirs)).round(2).tolist(),
                "their_size_mm": (1e3 * (theirs.max(0) - theirs.min(0))).round(1).tolist(),
            })
    if not rows:
        raise FileNotFoundError(f"no known object clouds under {data_dir}/{{train,test}}/")
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'split':5} {'object':15} {'N':>5} {'chamfer':>8} {'recentred':>9} {'floor':>6} {'to-surf':>7} {'p95':>5}"
            "  their bbox centre (mm)  their size (mm)")
    out = [head, "-" * len(head)]
    for r in rows:
        out.append(f"{r['split']:5} {r['object']:15} {r['points']:5d} {r['chamfer_mm']:8.2f} {r['chamfer_recentred_mm']:9.2f} "
                   f"{r['sampling_floor_mm']:6.2f} {r['to_surface_mean_mm']:7.2f} {r['to_surface_p95_mm']:5.2f}  "
                   f"{str(r['their_bbox_centre_mm']):22} {r['their_size_mm']}")
    out.append("(mm. chamfer: symmetric mean nearest-neighbour distance, same N; floor: our sample vs another of ours;")
    out.append(" to-surf / p95: mean / 95th percentile distance of their points to our surface, sampled densely)")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab chamfer", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=None, help=f"folder with train/ and test/ (default: ${ENV_DATA} or ../shared/...)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    try:
        rows = compare(args.data or default_data_dir(), args.seed)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
