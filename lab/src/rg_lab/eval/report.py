"""The ablation's outputs: per-cell summary, ``summary.md``, Fig. 6 and Rerun recordings of trials."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .trials import CONDITION_NAMES, CONDITIONS, LABELS, OBJECTS


# ------------------------------------------------------------------ reporting
def final_pos_error_m(row: dict) -> float:
    """Fig. 6's final position error: after the final approach (rows from before it: the run's end)."""
    return row.get("final_pos_error_m", row["pos_error_m"])


def final_orientation_error(row: dict) -> float:
    return row.get("final_orientation_error", row["orientation_error"])


def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for obj in OBJECTS:
        for c in CONDITIONS:
            rs = [r for r in rows if r["object"] == obj and r["condition"] == c and r["grasp_ok"]]
            if not rs:
                continue
            ep = np.array([1000 * final_pos_error_m(r) for r in rs])
            eq = np.array([final_orientation_error(r) for r in rs])
            st = np.array([r["steps"] for r in rs])
            out.append({"object": obj, "label": LABELS[obj], "condition": c, "trials": len(rs),
                        "success_rate": float(np.mean([r["success"] for r in rs])),
                        "final_success_rate": float(np.mean([final_pos_error_m(r) < 0.005 and final_orientation_error(r) < 0.05
                                                             for r in rs])),
                        "pos_error_mm_mean": float(ep.mean()), "pos_error_mm_std": float(ep.std()),
                        "pos_error_mm_median": float(np.median(ep)),
                        "orientation_error_mean": float(eq.mean()), "orientation_error_std": float(eq.std()),
                        "orientation_error_median": float(np.median(eq)),
                        "steps_mean": float(st.mean()), "steps_std": float(st.std()),
                        "plan_found_rate": float(np.mean([r["plan_found"] for r in rs])) if c != "c3" else float("nan")})
    return out


GROUPS = (("B-E", ("cube",)), ("B-D", ("cube", "prism_w_handle")))
"""The paper's comparisons: the hard objects together (B-E; condition 1 has no model of E, so
its comparisons use B-D too), each a set of objects left out."""


def fisher_comparisons(rows: list[dict]) -> list[dict]:
    """Fisher's exact test of each pair of conditions on the same trials of the hard objects
    (``GROUPS``): successes / trials of each, the two-sided p and the one-sided p of the first
    condition doing better (``scipy.stats.fisher_exact``). Trials whose grasp failed are left out."""
    from scipy.stats import fisher_exact

    out = []
    for group, left_out in GROUPS:
        def tally(c: str) -> dict[str, bool]:
            return {r["key"].rsplit("/", 1)[0]: bool(r["success"]) for r in rows
                    if r["condition"] == c and r["object"] not in left_out and r["grasp_ok"]}

        for a, b in (("c1", "c3"), ("c2", "c3"), ("c1", "c2")):
            ta, tb = tally(a), tally(b)
            common = sorted(set(ta) & set(tb))  # the same trials under both conditions
            if not common:
                continue
            sa, sb, n = sum(ta[k] for k in common), sum(tb[k] for k in common), len(common)
            table = [[sa, n - sa], [sb, n - sb]]
            out.append({"group": group, "a": a, "b": b, "trials": n, "success_a": sa, "success_b": sb,
                        "p_two_sided": float(fisher_exact(table, alternative="two-sided")[1]),
                        "p_a_better": float(fisher_exact(table, alternative="greater")[1])})
    return out


def markdown(summary: list[dict], settings: dict, rows: list[dict]) -> str:
    lines = ["# Ablation in simulation (paper section V-A, Fig. 6)", "", f"Settings: `{json.dumps(settings)}`", "",
             "Success: at (5 mm, eq. 5 < 0.05) on the true pose when the controller's run ended. Final errors (Fig. 6): "
             "after it went on towards the goal until no progress; 'final within' is the share of trials whose final "
             "errors are within (5 mm, 0.05).", "",
             "| object | condition | trials | success | final within | final e_p mm (mean ± sd; median) | "
             "final e_q eq. 5 (mean ± sd; median) | steps (mean ± sd) | plan found |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        pf = "–" if s["condition"] == "c3" else f"{100 * s['plan_found_rate']:.0f} %"
        lines.append(f"| {s['label']} {s['object']} | {s['condition']} | {s['trials']} | {100 * s['success_rate']:.0f} % | "
                     f"{100 * s['final_success_rate']:.0f} % | "
                     f"{s['pos_error_mm_mean']:.1f} ± {s['pos_error_mm_std']:.1f}; {s['pos_error_mm_median']:.1f} | "
                     f"{s['orientation_error_mean']:.3f} ± {s['orientation_error_std']:.3f}; {s['orientation_error_median']:.3f} | "
                     f"{s['steps_mean']:.0f} ± {s['steps_std']:.0f} | {pf} |")
    groups = (("Objects B-E together", dict(GROUPS)["B-E"]),
              ("Objects B-D together (condition 1's objects)", dict(GROUPS)["B-D"]))
    for title, left_out in groups:
        lines += ["", f"{title}:", ""]
        for c in CONDITIONS:
            rs = [r for r in rows if r["condition"] == c and r["object"] not in left_out and r["grasp_ok"]]
            if rs:
                lines.append(f"- {c} ({CONDITION_NAMES[c]}): success {100 * np.mean([r['success'] for r in rs]):.0f} % of "
                             f"{len(rs)} trials; final e_p {1000 * np.mean([final_pos_error_m(r) for r in rs]):.1f} mm, "
                             f"e_q {np.mean([final_orientation_error(r) for r in rs]):.3f} (means)")
    tests = fisher_comparisons(rows)
    if tests:
        lines += ["", "Fisher's exact test on the same trials (p two-sided; one-sided: the first condition better):", "",
                  "| objects | conditions | trials | successes | p (two-sided) | p (first better) |", "|---|---|---|---|---|---|"]
        lines += [f"| {t['group']} | {t['a']} vs {t['b']} | {t['trials']} | {t['success_a']} vs {t['success_b']} | "
                  f"{t['p_two_sided']:.3g} | {t['p_a_better']:.3g} |" for t in tests]
    return "\n".join(lines) + "\n"


def figure(summary: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [("pos_error_mm", "final position error (mm)"), ("orientation_error", "final orientation error (eq. 5)"),
               ("steps", "control steps")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    width = 0.26
    for ax, (m, title) in zip(axes, metrics):
        for j, c in enumerate(CONDITIONS):
            xs, ys, es = [], [], []
            for i, obj in enumerate(OBJECTS):
                s = next((s for s in summary if s["object"] == obj and s["condition"] == c), None)
                if s is not None:
                    xs.append(i + (j - 1) * width)
                    ys.append(s[f"{m}_mean"])
                    es.append(s[f"{m}_std"])
            if xs:
                # ±1 sd, the lower bar cut at zero (errors and steps are never negative)
                lower = np.minimum(es, ys)
                ax.bar(xs, ys, width, yerr=[lower, es], capsize=3, label=f"condition {c[1]}: {CONDITION_NAMES[c]}")
        ax.set_xticks(range(len(OBJECTS)), [LABELS[o] for o in OBJECTS])
        ax.set_title(title)
    axes[0].axhline(5.0, color="k", lw=0.8, ls="--")
    axes[1].axhline(0.05, color="k", lw=0.8, ls="--")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def record_trial(row: dict, waypoints: list[dict], path: Path) -> None:
    """A Rerun recording of one trial: the object's trajectory, its waypoints and the goal (Fig. 7)."""
    import rerun as rr

    from rg_common.geometry import wxyz_to_xyzw
    from rg_common.objects import OBJECTS as SIZES

    rec = rr.RecordingStream(application_id="rg_eval", recording_id=row["key"])
    rec.save(str(path))
    size = SIZES[row["object"]].size_m
    traj = row["trajectory"]
    wp = np.array([w["pos_m"] for w in waypoints])
    rec.log("waypoints", rr.Points3D(wp, radii=0.0015, labels=[f"w{i + 1}" for i in range(len(wp))]), static=True)
    rec.log("waypoints/path", rr.LineStrips3D([np.vstack([traj["pos_m"][0], wp])]), static=True)
    for k, (p, q) in enumerate(zip(traj["pos_m"], traj["quat_wxyz"])):
        rec.set_time("step", sequence=2 * k)
        rec.log("object", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=wxyz_to_xyzw(q))))
        rec.log("object/box", rr.Boxes3D(half_sizes=[np.asarray(size) / 2]))
        rec.log("trajectory", rr.Points3D([p], radii=0.0005))
    rec.flush()
