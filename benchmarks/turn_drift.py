"""How far the object's origin moves in the first control steps of the primitive-step benchmark's
turns, against each turn's outcome (``docs/manipulation.md`` round 13).

    uv run python benchmarks/turn_drift.py results/primitive_steps/grasp4n_tuning_seed3 [--steps 20]

A turn is about the object's origin, so any displacement of the origin is unwanted. For every
turn case of the folder (its ``cases.json``) the episode is simulated again for ``--steps``
control steps (the same reset seed, so the same start as the committed run) and the origin's
displacement is compared with the committed outcome (``results.jsonl``). Prints per object the
median and 90th percentile of the displacement, and the medians over the successes and the
failures."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folder", help="an `rg eval --steps` output folder")
    p.add_argument("--steps", type=int, default=20)
    a = p.parse_args(argv)
    from rg_common.geometry import Pose
    from rg_controller.core import ControllerConfig
    from rg_controller.policy import AimAndRollPolicy
    from rg_lab.batch import EpisodeSpec, run_episode
    from rg_sim.sim import HandSim

    folder = Path(a.folder)
    cases = json.loads((folder / "cases.json").read_text())
    outcome = {r["key"]: r["success"] for r in map(json.loads, (folder / "results.jsonl").read_text().splitlines()) if r}
    drift: dict[str, list[tuple[float, bool]]] = {}
    for key, object_cases in cases.items():
        obj = key.split("/")[-1]
        sim = HandSim(obj)
        for c in object_cases:
            g = c["goals"]["rot"]
            policy = AimAndRollPolicy(Pose.of(g["goal"]["pos_m"], g["goal"]["quat_wxyz"]), ControllerConfig(), object_name=obj)
            start = Pose.of(c["requested"]["pos_m"], c["requested"]["quat_wxyz"])
            traj = run_episode(sim, EpisodeSpec(obj, start, seed=c["sim_seed"], steps=a.steps + 1), policy)
            pos = np.asarray(traj.object_pos_m)
            d_mm = 1e3 * float(np.linalg.norm(pos[min(a.steps, len(pos) - 1)] - pos[0]))
            drift.setdefault(obj, []).append((d_mm, bool(outcome.get(f"{obj}/rot/{c['index']}"))))
    for obj, rows in drift.items():
        d = np.array([x for x, _ in rows])
        ok = np.array([s for _, s in rows])
        fail = f"{np.median(d[~ok]):.2f} mm (n {(~ok).sum()}: {', '.join(f'{x:.2f}' for x in sorted(d[~ok]))})" if (~ok).any() else "none"
        print(f"{obj}: origin moved in {a.steps} steps, median {np.median(d):.2f} mm, p90 {np.percentile(d, 90):.2f} mm; "
              f"successes {np.median(d[ok]):.2f} mm (n {ok.sum()}), failures {fail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
