"""``rg lab``: the offline work's one command tree (also installed as ``rg-lab``).

Each subcommand is a module of this package with its own ``main(argv)`` and ``--help``; the
tree imports a module only when its subcommand runs, so ``rg lab --help`` is instant.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

COMMANDS: dict[str, tuple[str, str]] = {
    "datagen": ("rg_lab.data.datagen", "reachability data: controller episodes in the sim -> labelled shards"),
    "relabel": ("rg_lab.data.relabel", "the same pairs simulated again with the installed controller and physics"),
    "stats": ("rg_lab.data.stats", "what a dataset folder holds (pairs, positive rates per object)"),
    "repeatability": ("rg_lab.data.repeatability", "how often a label repeats when the same pair is re-run"),
    "train": ("rg_lab.train.train", "train one reachability classifier"),
    "train-all": ("rg_lab.train.train_all", "train the shipped models (per-object and unified), then the card"),
    "card": ("rg_lab.train.card", "write the model card of a models folder"),
    "fresh": ("rg_lab.train.fresh", "score the models on freshly simulated pairs"),
    "revalidate": ("rg_lab.train.revalidate", "recompute a model's sidecar metrics from its weights"),
    "hold": ("rg_lab.train.hold", "train the hold model P(grasp holds | pose) (a study: no gain as a feature)"),
    "eval": ("rg_lab.eval.evaluate", "the paper's ablation in simulation (same as `rg eval`)"),
    "fig7": ("rg_lab.eval.fig7", "Fig. 7-style figure: trajectories as object ghosts along the path"),
    "baseline": ("rg_lab.eval.baseline", "the controller alone on random start/goal pairs"),
    "compare": ("rg_lab.eval.compare", "two results folders of the same trials, trial by trial (McNemar's test)"),
    "timestep-study": ("rg_lab.studies.timestep_study", "how the physics step changes outcomes"),
    "chamfer": ("rg_lab.studies.chamfer", "the model's objects against the authors' point clouds"),
    "linkage": ("rg_lab.studies.linkage_opt", "optimise the palm's Sarrus linkage"),
    "pick": ("rg_lab.grasp.pick", "pick objects off a table with the hand upside down (paper V-B)"),
    "grasp-quality": ("rg_lab.grasp.quality", "L1 grasp quality of V3 (four contacts) against V2 (three), paper III-B"),
}


def usage() -> str:
    width = max(len(c) for c in COMMANDS)
    lines = ["usage: rg lab COMMAND [ARGS...]   (COMMAND --help for its options)", "", "commands:"]
    lines += [f"  {name:<{width}}  {what}" for name, (_, what) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"rg lab: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
