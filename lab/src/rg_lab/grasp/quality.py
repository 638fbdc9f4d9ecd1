"""``rg lab grasp-quality``: the paper's section III-B (V2 against V3) measured in simulation.

For every manipulation object, ``--poses`` seeded random poses in the workspace (positions
uniform in the box, orientations uniform in SO(3)) are grasped by the sim's reset (place, close
the hand, settle). A grasp counts when all four rollers touch the object. Its contacts are read
from MuJoCo (one per finger: the mean of that roller's contact points, the mean inward normal),
and the L1 wrench space (``wrench.py``) is computed twice on the same grasp:

* **V3**: the four contacts (fingers A, B, C and the palm D);
* **V2**: the three finger contacts A, B, C (the three-finger Roller Grasper V2: palm removed).

Friction ``--mu`` (default: the sim's roller sliding friction), ``--edges`` cone edges, torques
about the object's centre of mass divided by its largest centre-to-surface distance. Outputs in
``--out``: ``grasps.jsonl`` (one line per pose; resumable), ``summary.md`` (per object: grasps,
force-closure rates, median volume and epsilon for V2 and V3, share of grasps where V3's volume
is larger) and ``quality.png`` (distributions).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, random_quat
from rg_common.object_geometry import object_model
from rg_common.objects import OBJECT_NAMES

from .wrench import DEFAULT_EDGES, Quality, grasp_quality

log = logging.getLogger("rg_lab.grasp")
V2_FINGERS = (0, 1, 2)
"""A, B, C: the three revolute fingers the V2 also has."""


def finger_contacts(sim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per finger (A, B, C, D): mean contact point (world), mean inward unit normal, touching flag."""
    d = sim.data
    obj = set(sim.object_geoms)
    pts = np.zeros((len(hand.FINGERS), 3))
    nrm = np.zeros((len(hand.FINGERS), 3))
    count = np.zeros(len(hand.FINGERS))
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        for k, rg in enumerate(sim.roller_geoms):
            if (g1 == rg and g2 in obj) or (g2 == rg and g1 in obj):
                n = np.array(c.frame[:3])  # points from geom1 to geom2
                pts[k] += c.pos
                nrm[k] += n if g1 == rg else -n  # into the object
                count[k] += 1
    touching = count > 0
    pts[touching] /= count[touching, None]
    norms = np.linalg.norm(nrm, axis=1)
    nrm[touching] /= norms[touching, None]
    return pts, nrm, touching


def torque_scale_m(name: str, com_obj_m: np.ndarray) -> float:
    """The object's largest distance from its centre of mass to its surface (object frame)."""
    v = np.concatenate([p.vertices() for p in object_model(name).parts])
    return float(np.max(np.linalg.norm(v - com_obj_m, axis=1)))


def random_pose(rng: np.random.Generator) -> Pose:
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(rng.uniform(-half, half), random_quat(rng))


def measure(sim, name: str, pose: Pose, seed: int, mu: float, edges: int) -> dict:
    res = sim.reset(name, pose, seed=seed)
    row: dict = {"object": name, "seed": seed, "requested": pose.to_dict(), "grasp_ok": bool(res.ok)}
    if not res.ok:
        return row | {"reason": res.reason}
    pts, nrm, touching = finger_contacts(sim)
    row["touching"] = touching.tolist()
    if not touching.all():
        return row | {"reason": "not every roller touches the object"}
    com = np.array(sim.data.xipos[sim.object_body])
    com_obj = np.array(sim.model.body_ipos[sim.object_body])
    rho = torque_scale_m(name, com_obj)
    v3 = grasp_quality(pts, nrm, com, mu, rho, edges)
    v2 = grasp_quality(pts[list(V2_FINGERS)], nrm[list(V2_FINGERS)], com, mu, rho, edges)
    return row | {"settled": res.pose.to_dict(), "points_m": pts.tolist(), "normals": nrm.tolist(), "com_m": com.tolist(),
                  "torque_scale_m": rho, "v3": _q(v3), "v2": _q(v2)}


def _q(q: Quality) -> dict:
    return {"volume": q.volume, "epsilon": q.epsilon, "force_closure": q.force_closure}


# ------------------------------------------------------------------ reporting
def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for name in OBJECT_NAMES:
        rs = [r for r in rows if r["object"] == name]
        ok = [r for r in rs if "v3" in r]
        if not rs:
            continue
        s = {"object": name, "poses": len(rs), "grasps": len(ok)}
        for v in ("v2", "v3"):
            vol = np.array([r[v]["volume"] for r in ok])
            eps = np.array([r[v]["epsilon"] for r in ok])
            s[v] = {"force_closure": float(np.mean(eps > 0)) if ok else float("nan"),
                    "volume_median": float(np.median(vol)) if ok else float("nan"),
                    "epsilon_median": float(np.median(eps)) if ok else float("nan"),
                    "epsilon_mean": float(np.mean(eps)) if ok else float("nan")}
        gain = [r["v3"]["volume"] > r["v2"]["volume"] * (1 + 1e-9) for r in ok]
        s["v3_volume_larger"] = float(np.mean(gain)) if ok else float("nan")
        s["v3_epsilon_larger"] = float(np.mean([r["v3"]["epsilon"] > r["v2"]["epsilon"] + 1e-12 for r in ok])) if ok else float("nan")
        out.append(s)
    return out


def markdown(summary: list[dict], settings: dict) -> str:
    lines = ["# Grasp quality: Roller Grasper V2 (fingers A-C) against V3 (A-C + palm D)", "",
             f"Command: `uv run rg lab grasp-quality {settings['argv']}`. L1 wrench space (paper III-B): "
             f"friction mu = {settings['mu']}, {settings['edges']} cone edges, unit normal force per contact, "
             "torques about the centre of mass divided by the largest centre-to-surface distance. "
             "V2 is the same grasp with the palm's contact removed.", "",
             "| object | grasps / poses | force closure V2 | V3 | median volume V2 | V3 | median epsilon V2 | V3 | V3 volume larger | V3 epsilon larger |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['object']} | {s['grasps']} / {s['poses']} | {s['v2']['force_closure']:.0%} | {s['v3']['force_closure']:.0%} | "
                     f"{s['v2']['volume_median']:.3g} | {s['v3']['volume_median']:.3g} | {s['v2']['epsilon_median']:.3g} | "
                     f"{s['v3']['epsilon_median']:.3g} | {s['v3_volume_larger']:.0%} | {s['v3_epsilon_larger']:.0%} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> None:
    """Box plots (whiskers 1.5 IQR, no fliers) of both metrics per object, V2 beside V3."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in OBJECT_NAMES if any(r["object"] == n and "v3" in r for r in rows)]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, metric, label in ((axes[0], "volume", "wrench-space volume (6-D)"), (axes[1], "epsilon", "epsilon (largest ball)")):
        data, pos, colors = [], [], []
        for i, n in enumerate(names):
            ok = [r for r in rows if r["object"] == n and "v3" in r]
            for j, v in enumerate(("v2", "v3")):
                data.append([r[v][metric] for r in ok])
                pos.append(3 * i + j)
                colors.append("#999999" if v == "v2" else "#2b7bba")
        bp = ax.boxplot(data, positions=pos, widths=0.8, patch_artist=True, showfliers=False)
        for patch, c in zip(bp["boxes"], colors):
            patch.set_facecolor(c)
        ax.set_xticks([3 * i + 0.5 for i in range(len(names))], names, rotation=20)
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0.0)
    from matplotlib.patches import Patch

    axes[0].legend([Patch(facecolor="#999999"), Patch(facecolor="#2b7bba")], ["V2 (A, B, C)", "V3 (A, B, C, D)"], loc="upper right")
    fig.suptitle("L1 grasp quality of the same simulated grasps, with and without the palm finger")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ command
def main(argv: list[str] | None = None) -> int:
    from rg_sim.mjcf import FRICTION
    from rg_sim.sim import HandSim
    from tqdm import tqdm

    p = argparse.ArgumentParser(prog="rg lab grasp-quality", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/grasp_quality")
    p.add_argument("--objects", default=",".join(OBJECT_NAMES))
    p.add_argument("--poses", type=int, default=40, help="random poses per object (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mu", type=float, default=FRICTION[0], help="friction coefficient (default: the sim's, %(default)s)")
    p.add_argument("--edges", type=int, default=DEFAULT_EDGES, help="friction cone edges (default: %(default)s)")
    a = p.parse_args(argv)
    objects = [o for o in a.objects.split(",") if o]
    bad = [o for o in objects if o not in OBJECT_NAMES]
    if bad:
        p.error(f"unknown objects {bad}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = {"poses": a.poses, "seed": a.seed, "mu": a.mu, "edges": a.edges}
    sp = out / "settings.json"
    if sp.exists() and {k: v for k, v in json.loads(sp.read_text()).items() if k in settings} != settings:
        print(f"rg lab grasp-quality: {out} was made with other settings; pass another --out", flush=True)
        return 2
    settings["argv"] = " ".join(argv if argv is not None else [])
    sp.write_text(json.dumps(settings, indent=2) + "\n")
    path = out / "grasps.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []
    done = {(r["object"], r["seed"]) for r in rows}
    sim = HandSim(objects[0])
    jobs = [(o, a.seed * 100_000 + i) for o in objects for i in range(a.poses)]
    with path.open("a") as f:
        for name, seed in tqdm([j for j in jobs if j not in done], desc="grasps"):
            row = measure(sim, name, random_pose(np.random.default_rng(seed)), seed, a.mu, a.edges)
            f.write(json.dumps(row) + "\n")
            f.flush()
            rows.append(row)
    summary = summarise(rows)
    (out / "summary.md").write_text(markdown(summary, settings))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    figure(rows, out / "quality.png")
    print((out / "summary.md").read_text())
    return 0
