"""Where the controller thinks its rollers touch the object, against where the sim's contacts are,
and how often each roller is out of contact, per primitive-step case and outcome
(``docs/manipulation.md`` round 14).

    uv run python benchmarks/contact_agreement.py results/primitive_steps/grasp4n_tuning_seed3 \
        [--objects cube_w_opening] [--kind rot] [--steps 30]

For every case of the folder (its ``cases.json``; ``--kind`` picks the turn or the shift) the
episode is simulated again for ``--steps`` control steps from the same reset seed (the same start
as the committed run). Each step compares, per finger, the controller's contact point and normal
(``StepInfo.contact_points`` / ``contact_normals``: the shape model's closest points) with
MuJoCo's contacts between that roller and the object (their force-weighted mean position and
normal), and counts the steps on which the roller has no contact with the object in the sim.
Also reported: each roller's normal force after the first control step. Printed per case with
the committed outcome (``results.jsonl``), then per outcome the medians; ``--json`` writes the
rows."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

WEAK_FINGER_N = 0.5
WEAK_PALM_N = 0.05


def sim_contacts(sim) -> tuple[np.ndarray, np.ndarray]:
    """Per finger the force-weighted mean position of its roller's contacts with the object and
    their mean normal (pointing from the roller into the object); NaN rows where there is none."""
    n = len(sim.roller_geoms)
    pos_sum, nrm_sum, weight = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
    for k, c, force, sign in sim.roller_object_contacts():
        w = force + 1e-12  # a contact at zero force still counts as touching
        pos_sum[k] += w * np.asarray(c.pos)
        nrm_sum[k] += w * sign * np.asarray(c.frame[:3])
        weight[k] += w
    touching = weight > 0
    pos = np.full((n, 3), np.nan)
    nrm = np.full((n, 3), np.nan)
    pos[touching] = pos_sum[touching] / weight[touching, None]
    nrm[touching] = nrm_sum[touching] / np.linalg.norm(nrm_sum[touching], axis=1, keepdims=True)
    return pos, nrm


def trace_case(sim, obj: str, case: dict, kind: str, steps: int, config=None) -> dict:
    """One case's first ``steps`` control steps: per step and finger the distance (mm) and angle
    (deg) between the controller's contact and the sim's, NaN where the sim has none."""
    from rg_common.geometry import Pose
    from rg_controller.core import ControllerConfig
    from rg_controller.policy import AimAndRollPolicy
    from rg_lab.batch import EpisodeSpec, run_episode

    g = case["goals"][kind]
    controller = AimAndRollPolicy(Pose.of(g["goal"]["pos_m"], g["goal"]["quat_wxyz"]), config or ControllerConfig(),
                                  object_name=obj)
    log: dict = {"dist_mm": [], "angle_deg": [], "forces_n": []}

    def policy(obs):
        targets = controller(obs)
        info = controller.info
        # the sim's contacts at the state the controller has just seen
        pos, nrm = sim_contacts(sim)
        log["dist_mm"].append(1e3 * np.linalg.norm(np.asarray(info.contact_points) - pos, axis=1))
        cos = np.clip(np.sum(np.asarray(info.contact_normals) * nrm, axis=1), -1.0, 1.0)
        log["angle_deg"].append(np.degrees(np.arccos(cos)))
        log["forces_n"].append(np.asarray(obs.roller_forces_n, dtype=float).copy())
        return targets

    start = Pose.of(case["requested"]["pos_m"], case["requested"]["quat_wxyz"])
    traj = run_episode(sim, EpisodeSpec(obj, start, seed=case["sim_seed"], steps=steps), policy)
    d = np.array(log["dist_mm"]) if log["dist_mm"] else np.full((0, 4), np.nan)
    a = np.array(log["angle_deg"]) if log["angle_deg"] else np.full((0, 4), np.nan)
    first = log["forces_n"][1] if len(log["forces_n"]) > 1 else (log["forces_n"][0] if log["forces_n"] else np.full(4, np.nan))
    dist, ang = _column_medians(d), _column_medians(a)
    return {"grasp_ok": bool(traj.grasp_ok), "steps": int(len(d)), "dist_mm_median": dist.tolist(),
            "angle_deg_median": ang.tolist(), "no_contact_steps": np.isnan(d).sum(axis=0).astype(int).tolist(),
            "forces_after_first_step_n": np.asarray(first).tolist()}


def _column_medians(x: np.ndarray) -> np.ndarray:
    """Per column the median of its finite entries (NaN for a column without any)."""
    out = np.full(x.shape[1] if x.ndim == 2 else 4, np.nan)
    for j in range(len(out)):
        col = x[:, j][np.isfinite(x[:, j])] if len(x) else np.empty(0)
        if col.size:
            out[j] = float(np.median(col))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folder", help="an `rg eval --steps` output folder")
    p.add_argument("--objects", default=None, help="comma-separated (default: every object of the folder)")
    p.add_argument("--kind", default="rot", choices=("rot", "trans"))
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--json", default=None, help="write the rows here")
    a = p.parse_args(argv)
    from rg_sim.sim import HandSim

    folder = Path(a.folder)
    cases = json.loads((folder / "cases.json").read_text())
    results = folder / "results.jsonl"
    outcome = {r["key"]: r["success"] for r in map(json.loads, results.read_text().splitlines()) if r} if results.exists() else {}
    wanted = set(a.objects.split(",")) if a.objects else None
    rows = []
    for key, object_cases in cases.items():
        obj = key.split("/")[-1]
        if wanted is not None and obj not in wanted:
            continue
        sim = HandSim(obj)
        for c in object_cases:
            row = {"object": obj, "index": c["index"], "kind": a.kind,
                   "success": outcome.get(f"{obj}/{a.kind}/{c['index']}"), **trace_case(sim, obj, c, a.kind, a.steps)}
            rows.append(row)
            tag = {True: "ok  ", False: "FAIL", None: "?   "}[row["success"]]
            print(f"{obj} {a.kind} {c['index']:2d} {tag} contact distance mm {np.round(row['dist_mm_median'], 1)} "
                  f"normal deg {np.round(row['angle_deg_median'], 1)} steps without contact {row['no_contact_steps']} "
                  f"forces after step 1 N {np.round(row['forces_after_first_step_n'], 1)}")
    for label, sel in (("successes", True), ("failures", False)):
        group = [r for r in rows if r["success"] is sel]
        if not group:
            continue
        d = np.array([r["dist_mm_median"] for r in group], dtype=float)
        nc = np.array([r["no_contact_steps"] for r in group])
        print(f"{label} ({len(group)}): median contact distance {np.median(d[np.isfinite(d)]):.2f} mm; most steps without contact of "
              f"any roller, median {np.median(nc.max(axis=1)):.0f} of {a.steps}")
    known = [r for r in rows if r["success"] is not None and r["grasp_ok"]]
    if known:
        f = np.array([r["forces_after_first_step_n"] for r in known], dtype=float)
        weak = (f[:, :3].min(axis=1) < WEAK_FINGER_N) | (f[:, 3] < WEAK_PALM_N)
        ok = np.array([bool(r["success"]) for r in known])
        print(f"starts with a revolute roller under {WEAK_FINGER_N} N or the palm's under {WEAK_PALM_N} N after step 1: "
              f"{int(weak.sum())} of {len(known)}, success {int(ok[weak].sum())} of {int(weak.sum())}; "
              f"the others {int(ok[~weak].sum())} of {int((~weak).sum())}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
