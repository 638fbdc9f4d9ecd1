"""The model card: ``MODEL_CARD.md`` in a models folder, written from what the folder holds.

    rg lab card [--models services/planner/src/rg_planner/models] [--check]

Per model, from its sidecar ``NAME.json`` (``train.py``, completed by ``train_all.py``): training
objects; data size (rows = pose pairs before symmetry augmentation, positives, sampled vs
rebalanced, per object); physics and controller version; split; architecture, parameter count
and file size; training time, epochs and why it stopped; validation metrics (accuracy, precision,
recall at 0.5 and at the planner's 0.75, ROC AUC; per object for the unified model); and, when
``NAME.fresh.json`` exists (``fresh.py``), precision on pairs simulated after training. A
"Limitations" section says where the evidence is thin (less data than the issue's 20 000-pair
target, few validation positives, few fresh pairs predicted positive, no fresh check).

The card is a pure function of the folder's files (no clock), so ``--check`` (and the shipped-model
test) can tell whether it is up to date.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path
from typing import Any

from rg_lab.data.dataset import file_sha256  # noqa: F401 - re-exported (fresh, revalidate, train_all)

CARD_NAME = "MODEL_CARD.md"
SIDECAR_SUFFIX = ".json"
FRESH_SUFFIX = ".fresh.json"
MODEL_SUFFIX = ".pt"
PLANNER_THRESHOLD = 0.75
TARGET_PAIRS = 20_000
"""The issue's dataset size target (pose pairs)."""
TARGET_UNIFIED_AUC = 0.85
TARGET_FRESH_PRECISION = 0.8
MAX_FOLDER_BYTES = 20 * 1024 * 1024
FEW_POSITIVES = 30
"""Fewer validation positives (or fresh predicted positives) than this: the card says the number is rough."""
MODEL_ORDER = ("unified", "cube", "cube_w_opening", "mug", "rectangular", "rectangular2")


def default_models_dir() -> Path:
    import rg_planner  # light: the package's __init__ imports nothing

    return Path(rg_planner.__file__).resolve().parent / "models"


# ------------------------------------------------------------------------ reading the folder
def model_names(folder: Path) -> list[str]:
    """Models in the folder: every ``NAME.pt`` and every ``NAME.json`` sidecar (so a sidecar
    without weights, or weights without a sidecar, shows up), unified first."""
    names = {p.stem for p in folder.glob(f"*{MODEL_SUFFIX}") if not p.name.startswith(".")}
    names |= {p.name[: -len(SIDECAR_SUFFIX)] for p in folder.glob(f"*{SIDECAR_SUFFIX}")
              if not p.name.startswith(".") and not p.name.endswith(FRESH_SUFFIX)}
    rank = {n: i for i, n in enumerate(MODEL_ORDER)}
    return sorted(names, key=lambda n: (rank.get(n, len(rank)), n))


def load_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def folder_files(folder: Path) -> list[Path]:
    """Regular files in the folder (not the card itself, not hidden temporaries)."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.name != CARD_NAME and not p.name.startswith("."))


# ------------------------------------------------------------------------ formatting
def num(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int):
        return f"{x:,}".replace(",", " ")
    return f"{x:.{digits}f}"


def pct(a: Any, b: Any) -> str:
    if a is None or not b:
        return "n/a"
    return f"{100.0 * a / b:.1f} %"


def size(n: int) -> str:
    if n >= 1024 * 1024:
        return f"{n / (1024 * 1024):.2f} MB"
    return f"{n / 1024:.0f} KB"


def controller_summary(version: str) -> str:
    """``rg-controller X aim-and-roll {config json}`` -> name, config digest and step budget."""
    head, sep, rest = version.partition(" {")
    if not sep:
        return version
    try:
        cfg = json.loads("{" + rest)
    except ValueError:
        return version
    digest = hashlib.sha1(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:10]
    extra = f", max_steps {cfg['max_steps']}" if "max_steps" in cfg else ""
    return f"{head} (config sha1 {digest}{extra})"


def physics_summary(text: str) -> str:
    try:
        p = json.loads(text) if isinstance(text, str) else dict(text)
    except ValueError:
        return str(text)
    parts = []
    if p.get("engine"):
        parts.append(str(p["engine"]))
    if p.get("timestep_s") is not None:
        parts.append(f"timestep {1000 * float(p['timestep_s']):g} ms")
    if p.get("substeps") is not None:
        parts.append(f"{p['substeps']} substeps")
    if p.get("control_period_s") is not None:
        parts.append(f"control period {1000 * float(p['control_period_s']):g} ms")
    from rg_lab.data.datagen import GRASP_FORCE_KEY, GRASP_FORCE_UNRECORDED_N

    force = p.get(GRASP_FORCE_KEY)
    parts.append(f"grasp {float(force):g} N per finger" if force is not None
                 else f"grasp not recorded ({GRASP_FORCE_UNRECORDED_N:g} N per finger)")
    return ", ".join(parts) or json.dumps(p, sort_keys=True)


def stop_reason(side: dict[str, Any]) -> str:
    s = side.get("settings") or {}
    run, cap, t = side.get("epochs_run"), s.get("max_time_s"), side.get("train_time_s")
    if run is not None and s.get("epochs") is not None and run >= s["epochs"]:
        return f"the epoch limit ({s['epochs']})"
    if cap is not None and t is not None and t >= cap:
        return f"the time cap ({num(float(cap), 0)} s)"
    what = "mean per-object validation AUC" if s.get("select") == "object_auc" else "validation AUC"
    return f"early stopping ({s.get('patience', '?')} epochs without a better {what})"


def architecture(side: dict[str, Any]) -> str:
    m = (side.get("settings") or {}).get("model") or {}
    pooling = {"meanmax": "mean+max", "mean": "mean"}.get(m.get("pooling"), str(m.get("pooling")))
    widths = "-".join(str(w) for w in m.get("point_widths", []))
    head = "-".join(str(w) for w in m.get("head_widths", []))
    return (f"PointNet pair classifier: {m.get('n_points', '?')} points, point MLP 12-{widths}, {pooling} pooling of every "
            f"layer, pose-pair features {'on' if m.get('pose_features') else 'off'}, head {head}-1, dropout "
            f"{m.get('dropout', 0)}")


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """95 % Wilson score interval of a proportion ``k / n`` (None when ``n == 0``)."""
    if n <= 0:
        return None
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


# ------------------------------------------------------------------------ sections
def _metrics_table(m: dict[str, Any]) -> list[str]:
    t = PLANNER_THRESHOLD
    return [
        "| threshold | accuracy | precision | recall |",
        "|---|---|---|---|",
        f"| 0.5 | {num(m.get('accuracy'))} | {num(m.get('precision'))} | {num(m.get('recall'))} |",
        f"| {t} (planner) | {num(m.get(f'accuracy@{t}'))} | {num(m.get(f'precision@{t}'))} | {num(m.get(f'recall@{t}'))} |",
    ]


def _per_object_table(per: dict[str, Any]) -> list[str]:
    rows = ["| object | pairs | positives | ROC AUC | accuracy@0.5 | precision@0.5 | recall@0.5 |",
            "|---|---|---|---|---|---|---|"]
    for o, v in per.items():
        rows.append(f"| {o} | {num(v.get('n'))} | {num(v.get('positives'))} | {num(v.get('auc'))} | "
                    f"{num(v.get('accuracy'))} | {num(v.get('precision'))} | {num(v.get('recall'))} |")
    return rows


def fresh_state(name: str, folder: Path) -> tuple[dict[str, Any] | None, bool]:
    """The fresh-pair results of a model and whether they belong to the current weights."""
    fresh = load_json(folder / f"{name}{FRESH_SUFFIX}")
    if not fresh:
        return None, False
    pt = folder / f"{name}{MODEL_SUFFIX}"
    current = pt.is_file() and fresh.get("model_sha256") == file_sha256(pt)
    return fresh, current


def _fresh_section(fresh: dict[str, Any], current: bool) -> list[str]:
    t = fresh.get("threshold", PLANNER_THRESHOLD)
    dist = fresh.get("distribution", "uniform")
    dist_s = "the planner's own edges (`planner_edges`)" if dist == "planner" else "uniform pairs"
    lines = [f"- **Fresh pairs** ({dist_s}, simulated after training with pair seed {fresh.get('seed')}, disjoint "
             f"from the training data's generator seeds; {fresh.get('steps')} control steps; scored at {t}):"]
    if not current:
        lines.append("  **stale: these results were measured on other weights (the model was retrained since); "
                     "rerun `fresh.py`.**")
    if fresh.get("controller_matches_training") is False:
        lines.append("  **the controller version differs from the training data's.**")
    lines += ["", f"| object | pairs | reached (rate) | predicted reachable @{t} | precision @{t} (95 % CI) | "
                  f"recall @{t} | ROC AUC | note |",
              "|---|---|---|---|---|---|---|---|"]
    for o, r in (fresh.get("results") or {}).items():
        ci = r.get("precision_ci95")
        ci_s = f" ({num(ci[0], 2)}-{num(ci[1], 2)})" if ci else ""
        lines.append(f"| {o} | {num(r.get('pairs'))} | {num(r.get('positives'))} ({pct(r.get('positives'), r.get('pairs'))}) | "
                     f"{num(r.get('predicted_positive'))} | {num(r.get('precision'))}{ci_s} | {num(r.get('recall'))} | "
                     f"{num(r.get('auc'))} | {r.get('note') or ''} |")
    kinds = [(o, r["by_kind"]) for o, r in (fresh.get("results") or {}).items() if r.get("by_kind")]
    if kinds:
        lines += ["", f"  Per edge kind: share of the candidate edges rated above {t} (what the RRT may take), "
                      f"precision and recall there:", "",
                  f"| object | kind | pairs | reached | above {t} | precision | recall | ROC AUC |",
                  "|---|---|---|---|---|---|---|---|"]
        for o, by in kinds:
            for k, r in by.items():
                share = r.get("share_above_threshold")
                lines.append(f"| {o} | {k} | {num(r.get('pairs'))} | {pct(r.get('positives'), r.get('pairs'))} | "
                             f"{'n/a' if share is None else f'{100 * share:.0f} %'} | {num(r.get('precision'))} | "
                             f"{num(r.get('recall'))} | {num(r.get('auc'))} |")
    return lines + [""]


def model_section(name: str, side: dict[str, Any] | None, folder: Path, limits: list[str]) -> list[str]:
    pt = folder / f"{name}{MODEL_SUFFIX}"
    out = [f"## {name}", ""]
    if not pt.is_file():
        out += [f"**No weights file `{pt.name}`** (a sidecar without a model).", ""]
        limits.append(f"`{name}`: sidecar without weights.")
    if side is None:
        out += [f"**No sidecar `{name}.json`**: nothing is known about how this model was trained.", ""]
        limits.append(f"`{name}`: shipped without a sidecar (no data size, metrics or settings).")
        return out
    d = side.get("data") or {}
    s = side.get("settings") or {}
    m = side.get("metrics") or {}
    rows = d.get("rows")
    src = d.get("by_source") or {}
    by_obj = ", ".join(f"{o} {num(v)}" for o, v in (d.get("by_object") or {}).items())
    out.append(f"- **Training objects**: {', '.join(side.get('objects') or [])}")
    out.append(f"- **Data**: {num(rows)} pose pairs (rows; before symmetry augmentation) from {num(d.get('shards'))} shards: "
               f"{num(src.get('sampled', 0))} sampled + {num(src.get('rebalanced', 0))} rebalanced (near positives); "
               f"{num(d.get('positives'))} reached ({pct(d.get('positives'), rows)}). By object: {by_obj}.")
    ds = side.get("dataset")
    if ds:
        out.append(f"- **Dataset files**: `{ds.get('dir')}`, {len(ds.get('files') or [])} shards (names, rows and SHA-256 "
                   f"in the sidecar); generator seeds {d.get('generator_seeds')}")
    else:
        limits.append(f"`{name}`: the sidecar does not list its data files (not trained by `train_all.py`): the "
                      "validation split cannot be rebuilt.")
    for p in d.get("physics") or []:
        out.append(f"- **Physics**: {physics_summary(p)}")
    for c in d.get("controller_versions") or []:
        out.append(f"- **Controller**: {controller_summary(c)}")
    out.append(f"- **Split**: by pose-pair group (a rebalanced pair stays with its parent; symmetry copies are made "
               f"from training rows only), validation fraction {s.get('val_fraction')}, seed {s.get('seed')}: "
               f"{num(d.get('train_rows'))} training rows ({num(d.get('train_groups'))} groups) / "
               f"{num(d.get('val_rows'))} validation rows ({num(d.get('val_groups'))} groups)")
    fbytes = pt.stat().st_size if pt.is_file() else side.get("file_bytes")
    out.append(f"- **Architecture**: {architecture(side)}; {num(side.get('parameters'))} parameters; "
               f"file {size(fbytes) if fbytes else 'n/a'}")
    hold = side.get("hold")
    if hold:
        hm = hold.get("metrics") or {}
        per = ", ".join(f"{o} {num(v.get('auc'))}" for o, v in (hm.get("per_object") or {}).items())
        out.append(f"- **Hold model** (`hold.py`, embedded, frozen; {num(hold.get('parameters'))} of the parameters): "
                   f"P(grasp holds) at fractions {hold.get('fractions')} of the start-goal path, trained on "
                   f"{num(hold.get('train_attempts'))} grasp attempts of {', '.join(hold.get('objects') or [])}; "
                   f"validation ({num(hm.get('n'))} attempts) ROC AUC {num(hm.get('auc'))}" + (f" (per object: {per})" if per and len(hm.get('per_object')) > 1 else ""))
    out.append(f"- **Training**: {num(side.get('epochs_run'))} epochs (best: {side.get('best_epoch')}), "
               f"{num(side.get('train_time_s'), 0)} s on {side.get('device')} (torch {side.get('torch')}), stopped by "
               f"{stop_reason(side)}; Adam lr {s.get('lr')}, weight decay {s.get('weight_decay')}, class-balanced batches "
               f"of {s.get('batch_size')}, symmetry augmentation {'on' if s.get('augment') else 'off'}, clouds "
               f"{s.get('cloud_samples')} samples x {s.get('cloud_copies')} subsets ({side.get('cloud_source', 'sim')}); "
               f"{side.get('code_version')}; created {side.get('created_utc')}")
    warm = side.get("warm_start")
    if warm:
        out.append(f"- **Warm start**: from `{warm.get('file')}` (SHA-256 `{str(warm.get('sha256'))[:12]}...`) instead of "
                   f"a random initialisation")
    pc = side.get("prior_correction")
    if pc:
        rates = "; ".join(f"{o} {100 * pc['natural_rate'][o]:.1f} % (batches {100 * pc['batch_rate'][o]:.1f} %, "
                          f"logit {pc['offsets'][o]:+.2f})" for o in sorted(pc["offsets"]))
        t = float(pc.get("temperature", 1.0))
        temp = (f"; temperature {t:.2f}, fitted to the sampled validation pairs (scores: sigmoid((logit + offset) / {t:.2f}))"
                if t != 1.0 else "; no temperature")
        out.append(f"- **Prior correction** (`prior.py`): positive rate of the sampled training pairs per object: {rates}; "
                   f"other clouds logit {pc['default']:+.2f}{temp}")
    out += ["", f"Validation ({num(m.get('n'))} pairs, {num(m.get('positives'))} reached): ROC AUC **{num(m.get('auc'))}**"
            + (f" (recomputed from the weights by `learn/revalidate.py`, {side['revalidated_utc']})" if side.get("revalidated_utc") else ""), ""]
    out += _metrics_table(m) + [""]
    if m.get("per_object"):
        out += ["Per object (validation):", ""] + _per_object_table(m["per_object"]) + [""]
        missing = sorted(set(side.get("objects") or []) - set(m["per_object"]))
        if missing:
            limits.append(f"`{name}`: no validation rows of {', '.join(missing)}.")
    fresh, current = fresh_state(name, folder)
    if fresh:
        out += _fresh_section(fresh, current)
        for o, r in (fresh.get("results") or {}).items():
            if r.get("note"):
                limits.append(f"`{name}` on fresh {o} pairs: {r['note']}")
        if not current:
            limits.append(f"`{name}`: the fresh-pair results are stale (measured on other weights).")
    else:
        limits.append(f"`{name}`: precision on fresh pairs not measured (`rg lab fresh --model {name}`).")
    if rows is not None and rows < TARGET_PAIRS:
        limits.append(f"`{name}`: trained on {num(rows)} pose pairs, below the issue's {num(TARGET_PAIRS)}-pair target; "
                      "its metrics are correspondingly noisy.")
    if m and m.get(f"precision@{PLANNER_THRESHOLD}") is None:
        limits.append(f"`{name}`: no validation pair scores {PLANNER_THRESHOLD} or more (precision at the planner's "
                      "threshold undefined).")
    if m.get("positives") is not None and m["positives"] < FEW_POSITIVES:
        limits.append(f"`{name}`: the validation set holds only {m['positives']} reached pairs.")
    return out


def _summary(names: list[str], sides: dict[str, dict | None], folder: Path) -> tuple[list[str], list[str]]:
    t = PLANNER_THRESHOLD
    rows = [f"| model | objects | pairs | val ROC AUC | val accuracy@0.5 | val precision@{t} | val recall@{t} | "
            f"fresh precision@{t} (predicted reachable / pairs) |",
            "|---|---|---|---|---|---|---|---|"]
    targets = []
    for n in names:
        side = sides.get(n) or {}
        m = side.get("metrics") or {}
        fresh, current = fresh_state(n, folder)
        fr = []
        for o, r in ((fresh or {}).get("results") or {}).items():
            fr.append(f"{o} {num(r.get('precision'), 2)} ({r.get('predicted_positive')}/{r.get('pairs')})")
        fr_s = "; ".join(fr) + ("" if current or not fresh else " (stale)") if fr else "not measured"
        rows.append(f"| {n} | {len(side.get('objects') or [])} | {num((side.get('data') or {}).get('rows'))} | "
                    f"{num(m.get('auc'))} | {num(m.get('accuracy'))} | {num(m.get(f'precision@{t}'))} | "
                    f"{num(m.get(f'recall@{t}'))} | {fr_s} |")
        if n == "unified":
            auc = m.get("auc")
            ok = auc is not None and auc >= TARGET_UNIFIED_AUC
            targets.append(f"- Unified validation ROC AUC >= {TARGET_UNIFIED_AUC}: **{'met' if ok else 'NOT met'}** "
                           f"({num(auc)}).")
        if fresh and current:
            for o, r in (fresh.get("results") or {}).items():
                p = r.get("precision")
                ok = p is not None and p >= TARGET_FRESH_PRECISION
                targets.append(f"- `{n}` on {r.get('pairs')} fresh {o} pairs: precision@{t} >= {TARGET_FRESH_PRECISION}: "
                               f"**{'met' if ok else 'NOT met'}** ({num(p)}, {r.get('predicted_positive')} predicted "
                               "reachable).")
    return rows, targets


def stale_lines(sides: dict[str, dict]) -> list[str]:
    """A warning when the models' training data were labelled by another controller than the
    installed one (the labels describe the controller: such models are stale)."""
    from rg_lab.data.datagen import controller_version, physics_matches, sim_physics

    now, physics = controller_version(), sim_physics()
    data = {n: (d or {}).get("data") or {} for n, d in sides.items()}
    stale = sorted(n for n, d in data.items() if any(v != now for v in d.get("controller_versions") or []))
    other_physics = sorted(n for n, d in data.items()
                           if any(not physics_matches(json.loads(p), physics) for p in d.get("physics") or []))
    out = []
    if stale:
        out += [f"**Stale: {', '.join(stale)}.** Their training pairs were labelled by another controller version than "
                "the installed one (`docs/manipulation.md`). Reachability labels describe the controller, so these "
                "scores describe the old one until the data are relabelled (`rg lab relabel`) and the models "
                "retrained (`rg lab train-all`).", ""]
    if other_physics:
        out += [f"**Stale: {', '.join(other_physics)}.** Their training pairs were simulated with other physics than "
                f"the installed sim's ({json.dumps(physics, sort_keys=True)}; the grasp force included): relabel "
                "(`rg lab relabel`) and retrain (`rg lab train-all`).", ""]
    return out


def geometry_stale(side: dict | None) -> list[str]:
    """Training objects of a model whose labels were simulated with another object shape than
    the installed one: a recorded digest that differs, or none recorded for an object whose model
    changed before digests were recorded (``GEOMETRY_REVISED_UNRECORDED``)."""
    from rg_common.object_geometry import GEOMETRY_REVISED_UNRECORDED, GEOMETRY_UNRECORDED, geometry_digest

    side = side or {}
    recorded = (side.get("data") or {}).get("object_geometries")
    if recorded is None:  # sidecars from before the digests: every object unrecorded
        recorded = {o: [GEOMETRY_UNRECORDED] for o in side.get("objects") or []}
    out = []
    for obj, digests in sorted(recorded.items()):
        try:
            now = geometry_digest(obj)
        except KeyError:
            continue
        if any(d != now and (d != GEOMETRY_UNRECORDED or obj in GEOMETRY_REVISED_UNRECORDED) for d in digests):
            out.append(obj)
    return out


def geometry_stale_lines(sides: dict[str, dict]) -> list[str]:
    stale = {n: geometry_stale(d) for n, d in sides.items()}
    stale = {n: objs for n, objs in stale.items() if objs}
    if not stale:
        return []
    which = "; ".join(f"{n} ({', '.join(objs)})" for n, objs in stale.items())
    return [f"**Object shapes changed since labelling: {which}.** Those objects' training pairs were simulated with "
            "another model of the object than the installed one (2026-12-17: the open cube and the mug got the rounded "
            "edges and flat rim of the authors' clouds, they were sharp boxes; `docs/manipulation.md` round 6). The "
            "labels describe the old shapes until those objects' data are regenerated (`rg lab datagen`) and the "
            "models retrained (`rg lab train-all`).", ""]


def render_card(folder: str | Path) -> str:
    folder = Path(folder)
    names = model_names(folder)
    sides = {n: load_json(folder / f"{n}{SIDECAR_SUFFIX}") for n in names}
    files = folder_files(folder)
    total = sum(p.stat().st_size for p in files)
    lines = [
        "# Reachability classifier: model card",
        "",
        "Written by `rg lab card` from the sidecars (`NAME.json`, from `train.py` / `train_all.py`) "
        "and the fresh-pair results (`NAME.fresh.json`, from `fresh.py`) in this folder; do not edit by hand.",
        "The planner loads `unified` by default (`--scorer learned --model unified`); `--model-per-object` uses an "
        "object's own model where there is one. Scores are probabilities under each object's own positive rate "
        "(the network's class-balanced output with the label-shift correction of `learn/prior.py` and the temperature "
        "fitted to the validation pairs, when the sidecar records them; older models: under the class-balanced prior); an edge is "
        f"reachable above the planner's threshold {PLANNER_THRESHOLD}.",
        "",
        f"Folder: {len(files)} files, {size(total)} in total (this card not counted; limit {size(MAX_FOLDER_BYTES)}).",
        "",
    ]
    if not names:
        lines += ["**No models in this folder.** Train them with `rg lab train-all --data data/reach "
                  f"--out {folder.name}`.", ""]
        return "\n".join(lines)
    lines += stale_lines(sides)
    lines += geometry_stale_lines(sides)
    table, targets = _summary(names, sides, folder)
    lines += ["## Summary", ""] + table + [""]
    if targets:
        lines += ["Issue targets:", ""] + targets + [""]
    limits: list[str] = []
    body: list[str] = []
    for n in names:
        body += model_section(n, sides[n], folder, limits)
    lines += ["## Limitations", ""] + ([f"- {x}" for x in limits] or ["- None recorded."]) + [""]
    lines += body
    return "\n".join(lines).rstrip() + "\n"


def write_card(folder: str | Path) -> Path:
    folder = Path(folder)
    path = folder / CARD_NAME
    tmp = folder / f".{CARD_NAME}.tmp"
    tmp.write_text(render_card(folder))
    tmp.replace(path)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab card", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", default=str(default_models_dir()), help="models folder (default: the package's)")
    p.add_argument("--check", action="store_true", help="only check that the card is up to date (exit 1 if not)")
    a = p.parse_args(argv)
    folder = Path(a.models)
    if not folder.is_dir():
        print(f"{folder} is not a folder", file=sys.stderr)
        return 2
    if a.check:
        path = folder / CARD_NAME
        ok = path.is_file() and path.read_text() == render_card(folder)
        print(f"{path}: {'up to date' if ok else 'missing or out of date'}")
        return 0 if ok else 1
    print(write_card(folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
