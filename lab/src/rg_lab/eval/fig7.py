"""``rg lab fig7``: a Fig. 7-style figure: manipulation trajectories drawn as ghosts of the
object along the path (start, a few poses on the way, the end), with the planned waypoints.

Trials come from an ablation folder (``rg eval``'s ``plans.json``: pairs and planned paths):
for each ``--objects`` entry, pair ``--pair`` under condition ``--condition`` is simulated again
(the same seeds as ``rg eval``; deterministic) with its trajectory kept, and drawn with
matplotlib (the objects' convex parts from ``rg_common.object_geometry``; the hand is not drawn).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rg_common.geometry import quat_to_matrix
from rg_common.object_geometry import object_model

from .execution import run_trial, trial_job
from .trials import LABELS, Trial

GHOSTS = 6


def _faces(name: str, pos: np.ndarray, quat: np.ndarray) -> list[np.ndarray]:
    rot = quat_to_matrix(quat)
    out = []
    for part in object_model(name).parts:
        v, tri = part.mesh()
        out.extend(v[tri] @ rot.T + pos)
    return out


def draw(rows: list[tuple[dict, list[dict]]], path: Path) -> None:
    """One row per trial: ``GHOSTS`` snapshots from start to end, the object solid at that time
    over a faint ghost of the goal, the centre's path so far as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(2.6 * GHOSTS, 2.8 * len(rows)))
    for r, (row, waypoints) in enumerate(rows):
        traj = row["trajectory"]
        pos, quat = np.asarray(traj["pos_m"]), np.asarray(traj["quat_wxyz"])
        goal = waypoints[-1] if waypoints else {"pos_m": pos[-1], "quat_wxyz": quat[-1]}
        picks = np.unique(np.linspace(0, len(pos) - 1, GHOSTS).astype(int))
        for j, i in enumerate(picks):
            ax = fig.add_subplot(len(rows), GHOSTS, r * GHOSTS + j + 1, projection="3d")
            ax.add_collection3d(Poly3DCollection(_faces(row["object"], np.asarray(goal["pos_m"]), np.asarray(goal["quat_wxyz"])),
                                                 alpha=0.12, facecolor="tab:red", edgecolor="none"))
            ax.add_collection3d(Poly3DCollection(_faces(row["object"], pos[i], quat[i]), alpha=0.55,
                                                 facecolor="tab:blue", edgecolor="k", linewidths=0.1))
            ax.plot(*pos[: i + 1].T, color="black", lw=1.2)
            for w in waypoints[:-1]:
                ax.scatter(*w["pos_m"], color="red", s=8)
            span = 0.045
            for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
                setter(-span, span)
            ax.set_box_aspect((1, 1, 1))
            ax.set_axis_off()
            step = int(round(i * 2))  # trajectories keep every 2nd control step
            title = f"step {step}" if j else f"{LABELS.get(row['object'], '')} {row['object']} ({row['condition']})\nstep 0"
            if j == len(picks) - 1:
                title = (f"step {step}: {'reached' if row['success'] else row['termination']}\n"
                         f"e_p {row['pos_error_m'] * 1e3:.1f} mm, e_q {row['orientation_error']:.3f}")
            ax.set_title(title, fontsize=8)
    fig.suptitle("Manipulation trajectories (blue: the object; red ghost: the goal; dots: planned waypoints)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab fig7", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ablation", default="results/ablation", help="an rg eval output folder (its plans.json and settings.json)")
    p.add_argument("--objects", default="cube,mug,rectangular")
    p.add_argument("--condition", default="c2", choices=("c1", "c2", "c3"))
    p.add_argument("--pair", type=int, default=0)
    p.add_argument("--out", default="docs/fig7.png")
    a = p.parse_args(argv)
    folder = Path(a.ablation)
    plans = json.loads((folder / "plans.json").read_text())
    settings = json.loads((folder / "settings.json").read_text())
    from rg_common.geometry import Pose

    pairs = {k.split("/", 1)[1]: [(Pose.of(s["pos_m"], s["quat_wxyz"]), Pose.of(g["pos_m"], g["quat_wxyz"])) for s, g in v]
             for k, v in plans.items() if k.startswith("pairs/")}
    from .protocol import NOMINAL, FinalApproach, Randomisation

    # folders from before the protocol ran repeat 0 nominal, with no final approach
    args = argparse.Namespace(seed=settings["seed"], steps_per_waypoint=settings["steps_per_waypoint"],
                              on_waypoint_failure=settings.get("on_waypoint_failure", "next"),
                              randomisation=Randomisation.from_dict(settings["randomisation"]) if "randomisation" in settings else NOMINAL,
                              final_approach=FinalApproach(**settings.get("final_approach", {"enabled": False})),
                              max_replans=settings.get("max_replans", 0),
                              replan_outside_mm=settings.get("replan_outside_mm", 0.0), plan_timeout_s=settings.get("plan_timeout_s", 30.0),
                              balanced_scores=settings.get("balanced_scores", False))
    rows = []
    for obj in [o for o in a.objects.split(",") if o]:
        job = trial_job(Trial(obj, a.pair, 0, a.condition), pairs, plans, args, keep_trajectory=True)
        row = run_trial(job)
        rows.append((row, job["waypoints"]))
        print(f"{obj}: {'success' if row['success'] else 'failed'} ({row['termination']}), "
              f"e_p {row['pos_error_m'] * 1e3:.1f} mm, e_q {row['orientation_error']:.3f}", flush=True)
    draw(rows, Path(a.out))
    print(f"figure: {a.out}")
    return 0
