"""Label repeatability: the summary's closed-form numbers and the repeat bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest
from rg_lab.data.datagen import Outcome
from rg_lab.data.repeatability import SEED_STRIDE, measure, summarize


def test_summary_numbers_by_hand():
    reached = np.array([[1, 1, 1, 1], [1, 1, 1, 0], [0, 0, 0, 0], [1, 0, 1, 0]])
    s = summarize(reached)
    assert s["pairs"] == 4 and s["repeats"] == 4
    assert s["reach_rate"] == pytest.approx((1 + 0.75 + 0 + 0.5) / 4)
    assert s["all_repeats_agree"] == pytest.approx(0.5)
    assert s["oracle_predicted_reachable"] == 2 and s["oracle_precision"] == pytest.approx((1 + 0.75) / 2)
    assert s["rate_histogram"] == {"0/4": 1, "1/4": 0, "2/4": 1, "3/4": 1, "4/4": 1}
    assert s["pairs_sometimes_reached"] == 3 and s["pairs_always_reached"] == 1


def test_summary_needs_two_repeats():
    with pytest.raises(ValueError):
        summarize(np.ones((3, 1)))


class SeedRunner:
    """Pair i: grasp fails when i % 5 == 4; reached iff (i + repeat) is even, except pair 0
    (always reached); pair 3's grasp fails on repeat 2."""

    def __init__(self):
        self.seeds = []

    def __call__(self, obj, starts, goals, seeds, steps, processes, advance):
        self.seeds.append(np.asarray(seeds).copy())
        out = []
        for s, g, seed in zip(starts, goals, seeds):
            i, r = int(seed) % SEED_STRIDE, int(seed) // SEED_STRIDE
            ok = i % 5 != 4 and not (i == 3 and r == 2)
            label = 1 if i == 0 else int((i + r) % 2 == 0)
            out.append(Outcome(ok, "" if ok else "grasp_failed", s, label, "reached" if label else "stuck", 10, 0.0, 0.0))
        advance(len(starts))
        return out


def test_measure_repeats_each_graspable_pair_with_new_seeds():
    runner = SeedRunner()
    res = measure("cube", pairs=10, repeats=3, seed=1, processes=1, steps=5, runner=runner)
    assert len(runner.seeds) == 3
    assert list(runner.seeds[0]) == list(range(10))
    kept = [i for i in range(10) if i % 5 != 4]
    assert list(runner.seeds[1]) == [SEED_STRIDE + i for i in kept]
    assert res["grasp_failures"] == 2 and res["dropped_regrasp_failures"] == 1
    # 7 pairs left: pair 0 always reached; the others alternate, so never all agree
    assert res["pairs"] == 7 and res["all_repeats_agree"] == pytest.approx(1 / 7)
    assert res["oracle_predicted_reachable"] == 1 and res["oracle_precision"] == 1.0
