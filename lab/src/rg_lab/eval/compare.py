"""``rg lab compare``: two results folders of the same trials, compared trial by trial.

    uv run rg lab compare BASE OTHER [OTHER ...] [--condition c2] [--group B-E=cube_w_opening,mug,...]
    uv run rg lab compare BASE OTHER --and BASE2 OTHER2 [--and BASE3 OTHER3 ...]   # seeds pooled

BASE and OTHER are folders written by ``rg lab baseline`` (``baseline.jsonl``), ``rg eval``
(``results.jsonl``) or ``rg eval --steps`` (``results.jsonl``) on the same trials (the same
seed and pairs, e.g. a controller option against the defaults). Trials are paired by their
``key`` (refused when the folders' ``settings.json`` record different seeds, or a paired
trial's recorded sim seed differs); a trial counts only where both runs grasped the object. Per object, per group and
over all: successes of each run, the trials OTHER won (it succeeds, BASE does not) and lost,
and McNemar's exact test on those discordant trials (two-sided: twice the binomial tail of
the smaller count, n = won + lost, p = 1/2), which is the test for paired outcomes: the
trials both runs share carry no information about the difference. The failures' terminations
are counted per run.

Pooled (``--and``): several seeds' pairs of folders, each pair checked and paired as above,
counted together (the trials of different pairs never meet: a key is taken per pair), so the
test sees every discordant trial of the seeds at once, as ``docs/manipulation.md`` reports a
setting over the six seeds it was not tuned on.

Why paired: the rounds of ``docs/manipulation.md`` compare settings on the same trials, and
the unpaired Fisher test on the two success counts ignores that, so it cannot tell a
+5 -1 change from noise as well as the paired test can; and a difference of one or two
trials in 64 moves with every setting (round 14).
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROW_FILES = ("baseline.jsonl", "results.jsonl")
DEFAULT_GROUPS = {"B-E": ("cube_w_opening", "mug", "rectangular", "prism_w_handle")}
"""The issue's hard objects taken together (reported when any of them is in the runs)."""


@dataclass(frozen=True)
class Tally:
    """Paired counts of one set of trials."""

    name: str
    trials: int
    base: int
    other: int
    won: int
    lost: int
    p_mcnemar: float
    base_failures: dict[str, int] = field(default_factory=dict)
    other_failures: dict[str, int] = field(default_factory=dict)


def mcnemar_exact_p(won: int, lost: int) -> float:
    """Two-sided exact McNemar p-value: 2 P(X <= min(won, lost)), X ~ Binomial(won + lost, 1/2),
    capped at 1 (1 when there is no discordant trial)."""
    if won < 0 or lost < 0:
        raise ValueError("counts must be >= 0")
    n, k = won + lost, min(won, lost)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def load_rows(folder: str | Path) -> dict[str, dict]:
    """The folder's trials by key (the first of :data:`ROW_FILES` it holds; a torn last line
    is skipped, as a resumed run would)."""
    folder = Path(folder)
    for name in ROW_FILES:
        path = folder / name
        if path.exists():
            rows: dict[str, dict] = {}
            for line in path.read_text().splitlines():
                if not line.strip():
                    continue
                try:
                    r = json.loads(line)
                except json.JSONDecodeError:
                    continue
                rows[str(r["key"])] = r
            return rows
    raise FileNotFoundError(f"{folder}: no {' or '.join(ROW_FILES)}")


def check_same_seed(base: str | Path, other: str | Path) -> None:
    """Folders whose ``settings.json`` record different seeds hold other trials under the same
    keys (the primitive-step rows carry no seed of their own): refused."""
    def seed(folder: str | Path):
        path = Path(folder) / "settings.json"
        return json.loads(path.read_text()).get("seed") if path.exists() else None

    a, b = seed(base), seed(other)
    if a is not None and b is not None and a != b:
        raise ValueError(f"{base} was run with seed {a}, {other} with seed {b}: other trials, they cannot be paired")


def _grasped(r: dict) -> bool:
    return bool(r.get("grasp_ok", True))


def tally(name: str, base: dict[str, dict], other: dict[str, dict], keys: list[str]) -> Tally:
    """Paired counts over ``keys`` (present in both, grasped in both)."""
    keys = [k for k in keys if _grasped(base[k]) and _grasped(other[k])]
    b = {k: bool(base[k]["success"]) for k in keys}
    o = {k: bool(other[k]["success"]) for k in keys}
    won = sum(o[k] and not b[k] for k in keys)
    lost = sum(b[k] and not o[k] for k in keys)

    def failures(rows: dict[str, dict], ok: dict[str, bool]) -> dict[str, int]:
        return dict(Counter(str(rows[k].get("termination")) for k in keys if not ok[k]))

    return Tally(name, len(keys), sum(b.values()), sum(o.values()), won, lost, mcnemar_exact_p(won, lost),
                 failures(base, b), failures(other, o))


def compare(base: dict[str, dict], other: dict[str, dict], condition: str | None = None,
            groups: dict[str, tuple[str, ...]] | None = None) -> list[Tally]:
    """Per object (in the order first seen), per group whose objects occur, and over all."""
    keys = [k for k in base if k in other and (condition is None or base[k].get("condition") == condition)]
    if not keys:
        raise ValueError("the two runs share no trial (other seeds or pairs?)" +
                         (f" of condition {condition}" if condition else ""))
    if differ := [k for k in keys if "sim_seed" in base[k] and "sim_seed" in other[k]
                  and base[k]["sim_seed"] != other[k]["sim_seed"]]:
        raise ValueError(f"{len(differ)} trials share a key but not their sim seed (e.g. {differ[0]}): the runs are of "
                         "other trials (another --seed?), so they cannot be paired")
    objects = list(dict.fromkeys(base[k]["object"] for k in keys))
    out = [tally(obj, base, other, [k for k in keys if base[k]["object"] == obj]) for obj in objects]
    for name, members in (DEFAULT_GROUPS if groups is None else groups).items():
        picked = [k for k in keys if base[k]["object"] in members]
        present = {base[k]["object"] for k in picked}
        if len(present) > 1:  # a group of one object is that object's row
            label = name if len(present) == len(set(members)) else f"{name} ({len(present)} of {len(set(members))} objects)"
            out.append(tally(label, base, other, picked))
    out.append(tally("all", base, other, keys))
    return out


def pooled_rows(pairs: list[tuple[str | Path, str | Path]]) -> tuple[dict[str, dict], dict[str, dict]]:
    """(base, other) rows of several pairs of folders, each pair checked for its seed, with every
    key taken per pair (``i:key``) so that the trials of two seeds never pair with each other."""
    base, other = {}, {}
    for i, (b, o) in enumerate(pairs):
        check_same_seed(b, o)
        base.update({f"{i}:{k}": r for k, r in load_rows(b).items()})
        other.update({f"{i}:{k}": r for k, r in load_rows(o).items()})
    return base, other


def markdown(base_name: str, other_name: str, tallies: list[Tally]) -> str:
    lines = [f"`{other_name}` against `{base_name}` (paired trials, both grasped)", "",
             "| trials | n | base | other | won | lost | McNemar p | base failures | other failures |",
             "|---|---|---|---|---|---|---|---|---|"]

    def ends(d: dict[str, int]) -> str:
        return ", ".join(f"{k} {v}" for k, v in sorted(d.items())) or "-"

    for t in tallies:
        lines.append(f"| {t.name} | {t.trials} | {t.base} | {t.other} | {t.won} | {t.lost} | {t.p_mcnemar:.3g} | "
                     f"{ends(t.base_failures)} | {ends(t.other_failures)} |")
    return "\n".join(lines) + "\n"


def parse_groups(items: list[str]) -> dict[str, tuple[str, ...]] | None:
    if not items:
        return None
    groups = {}
    for item in items:
        name, sep, objs = item.partition("=")
        members = tuple(o for o in objs.split(",") if o)
        if not sep or not name or not members:
            raise ValueError(f"--group wants NAME=object,object,..., got {item!r}")
        groups[name] = members
    return groups


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rg lab compare", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("base", help="the reference results folder")
    p.add_argument("others", nargs="+", metavar="other", help="folders compared with it, each on its own")
    p.add_argument("--condition", default=None, help="rg eval folders: only this condition's trials (e.g. c2)")
    p.add_argument("--group", action="append", default=[], metavar="NAME=OBJ,OBJ",
                   help="a group of objects reported together, repeatable (default: B-E)")
    p.add_argument("--and", dest="also", action="append", nargs=2, default=[], metavar=("BASE", "OTHER"),
                   help="another pair of folders (e.g. another seed) pooled with BASE OTHER, repeatable; "
                        "then only one OTHER")
    p.add_argument("--json", action="store_true", help="print JSON instead of markdown tables")
    return p


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    try:
        groups = parse_groups(a.group)
        base_name = a.base
        if a.also:
            if len(a.others) != 1:
                raise ValueError("--and pools pairs of folders: give one OTHER with BASE")
            pairs = [(a.base, a.others[0]), *map(tuple, a.also)]
            base, other = pooled_rows(pairs)
            base_name = " + ".join(b for b, _ in pairs)
            report = {" + ".join(o for _, o in pairs): compare(base, other, a.condition, groups)}
        else:
            base = load_rows(a.base)
            for o in a.others:
                check_same_seed(a.base, o)
            report = {o: compare(base, load_rows(o), a.condition, groups) for o in a.others}
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"rg lab compare: {e}")
        return 2
    if a.json:
        print(json.dumps({o: [asdict(t) for t in ts] for o, ts in report.items()}, indent=1))
    else:
        print("\n".join(markdown(base_name, o, ts) for o, ts in report.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
