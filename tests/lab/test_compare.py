"""``rg lab compare``: paired counts and McNemar's exact test against closed forms, on
synthetic results folders of the three formats' common fields."""

from __future__ import annotations

import json
import math

import pytest

from rg_lab.eval import compare as cmp


def test_mcnemar_exact_p_closed_forms():
    assert cmp.mcnemar_exact_p(0, 0) == 1.0
    assert cmp.mcnemar_exact_p(3, 0) == pytest.approx(2 / 8)  # 2 * (1/2)^3
    assert cmp.mcnemar_exact_p(5, 1) == pytest.approx(2 * (1 + 6) / 64)
    assert cmp.mcnemar_exact_p(1, 5) == cmp.mcnemar_exact_p(5, 1)
    assert cmp.mcnemar_exact_p(10, 10) == 1.0  # capped
    n = 40
    assert cmp.mcnemar_exact_p(30, 10) == pytest.approx(2 * sum(math.comb(n, i) for i in range(11)) / 2 ** n)
    with pytest.raises(ValueError):
        cmp.mcnemar_exact_p(-1, 2)


def _write(folder, name, rows):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"torn": ')


def _row(obj, i, success, term, grasp_ok=True):
    return {"key": f"{obj}/{i}/0/c3", "object": obj, "success": success, "termination": term, "grasp_ok": grasp_ok}


def test_paired_counts_leave_out_ungrasped_and_unshared_trials(tmp_path, capsys):
    base = [_row("mug", i, i < 2, "reached" if i < 2 else "timeout") for i in range(4)] + \
           [_row("rectangular", i, i == 0, "reached" if i == 0 else "dropped") for i in range(3)] + \
           [_row("cube", 0, True, "reached")]
    other = [_row("mug", 0, False, "stuck"), _row("mug", 1, True, "reached"), _row("mug", 2, True, "reached"),
             _row("mug", 3, True, "reached", grasp_ok=False),  # not grasped here: left out
             _row("rectangular", 0, True, "reached"), _row("rectangular", 1, True, "reached"),
             _row("rectangular", 2, True, "reached"),
             _row("prism_w_handle", 0, True, "reached")]  # not in the base run: left out
    _write(tmp_path / "a", "baseline.jsonl", base)
    _write(tmp_path / "b", "results.jsonl", other)
    tallies = {t.name: t for t in cmp.compare(cmp.load_rows(tmp_path / "a"), cmp.load_rows(tmp_path / "b"))}
    mug, rect = tallies["mug"], tallies["rectangular"]
    assert (mug.trials, mug.base, mug.other, mug.won, mug.lost) == (3, 2, 2, 1, 1)
    assert mug.base_failures == {"timeout": 1} and mug.other_failures == {"stuck": 1}
    assert (rect.trials, rect.base, rect.other, rect.won, rect.lost) == (3, 1, 3, 2, 0)
    group = tallies["B-E (2 of 4 objects)"]
    assert (group.trials, group.won, group.lost) == (6, 3, 1)
    assert group.p_mcnemar == pytest.approx(2 * 5 / 16)
    assert "cube" not in tallies  # only in the base run
    assert tallies["all"].trials == 6
    # the command: a markdown table, and clear errors
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert "| rectangular | 3 | 1 | 3 | 2 | 0 | 0.5 |" in out
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "nowhere")]) == 2
    assert "no baseline.jsonl or results.jsonl" in capsys.readouterr().out
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "b"), "--condition", "c2"]) == 2
    assert "share no trial" in capsys.readouterr().out
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "b"), "--group", "oops"]) == 2


def test_a_committed_run_against_itself_has_no_discordant_trial():
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "results" / "controller_baseline"
    rows = cmp.load_rows(folder)
    tallies = cmp.compare(rows, rows)
    assert all(t.won == 0 and t.lost == 0 and t.p_mcnemar == 1.0 and t.base == t.other for t in tallies)
    assert tallies[-1].name == "all" and tallies[-1].trials == sum(r["grasp_ok"] for r in rows.values())


def test_runs_of_other_trials_are_refused(tmp_path, capsys):
    """The same keys with other sim seeds (another --seed) are other trials, not pairs."""
    a = [{**_row("mug", 0, True, "reached"), "sim_seed": 11}]
    b = [{**_row("mug", 0, False, "stuck"), "sim_seed": 12}]
    _write(tmp_path / "a", "baseline.jsonl", a)
    _write(tmp_path / "b", "baseline.jsonl", b)
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "cannot be paired" in capsys.readouterr().out


def test_folders_run_with_other_seeds_are_refused(tmp_path, capsys):
    """Primitive-step rows carry no seed: the folders' settings say which trials they hold."""
    rows = [{"key": "cube/rot/0", "object": "cube", "success": True, "termination": "reached", "grasp_ok": True}]
    for name, seed in (("a", 2), ("b", 4), ("c", 2)):
        _write(tmp_path / name, "results.jsonl", rows)
        (tmp_path / name / "settings.json").write_text(json.dumps({"seed": seed}))
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "seed 2" in capsys.readouterr().out
    assert cmp.main([str(tmp_path / "a"), str(tmp_path / "c")]) == 0


def test_pooled_seeds_add_their_discordant_trials_and_never_pair_across_seeds(tmp_path, capsys):
    """Two seeds' folders with the same keys: pooled, each seed's trials pair only with their own
    (seed 1: won 1 lost 0; seed 2: won 2 lost 1 -> won 3 lost 1, p = 2 (1 + 4) / 16)."""
    def folder(name, seed, outcomes):
        rows = [{**_row("mug", i, ok, "reached" if ok else "timeout"), "sim_seed": 100 * seed + i}
                for i, ok in enumerate(outcomes)]
        _write(tmp_path / name, "baseline.jsonl", rows)
        (tmp_path / name / "settings.json").write_text(json.dumps({"seed": seed}))
        return str(tmp_path / name)

    b1, o1 = folder("b1", 1, [False, True]), folder("o1", 1, [True, True])
    b2, o2 = folder("b2", 2, [False, False, True, True]), folder("o2", 2, [True, True, False, True])
    base, other = cmp.pooled_rows([(b1, o1), (b2, o2)])
    mug = {t.name: t for t in cmp.compare(base, other)}["mug"]
    assert (mug.trials, mug.base, mug.other, mug.won, mug.lost) == (6, 3, 5, 3, 1)
    assert mug.p_mcnemar == pytest.approx(2 * 5 / 16)
    assert cmp.main([b1, o1, "--and", b2, o2]) == 0
    assert "| mug | 6 | 3 | 5 | 3 | 1 | 0.625 |" in capsys.readouterr().out
    # a pair of other seeds inside the pool, or two OTHERs with --and, are refused
    assert cmp.main([b1, o1, "--and", b2, o1]) == 2
    assert "seed 2" in capsys.readouterr().out
    assert cmp.main([b1, o1, o1, "--and", b2, o2]) == 2
    assert "one OTHER" in capsys.readouterr().out
