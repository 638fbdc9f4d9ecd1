"""The torch-free cloud helpers both scorers share: the cache of resampled clouds (by content,
least recently used dropped) and the check of the pose pairs."""

from __future__ import annotations

import numpy as np
import pytest

from rg_planner.learn.clouds import CLOUD_CACHE_SIZE, ResampledClouds, checked_pairs


def _clouds():
    made = []

    def provider(name):
        made.append(name)
        return np.random.default_rng(len(name)).normal(size=(100, 3))

    return ResampledClouds(16, lambda pts: pts.astype(np.float32), provider), made


def test_a_cloud_is_resampled_once_per_content():
    c, made = _clouds()
    a = c.get("cube")
    assert a.shape == (16, 3) and a.dtype == np.float32
    assert c.get("cube") is a and made == ["cube"]
    pts = np.random.default_rng(0).normal(size=(50, 3))
    b = c.get(pts)
    assert c.get(pts.copy()) is b  # same content, another array: a hit
    assert c.get(pts + 1e-9) is not b


def test_the_least_recently_used_cloud_is_dropped():
    c, made = _clouds()
    c.get("keep")
    for k in range(CLOUD_CACHE_SIZE):
        c.get("keep")  # used again each time: never the oldest
        c.get(f"o{k}")
    assert len(c) == CLOUD_CACHE_SIZE and made.count("keep") == 1
    c.get("o0")
    assert made.count("o0") == 2  # it was the oldest, dropped, made again


@pytest.mark.parametrize("starts,goals", [
    (np.zeros((2, 7)), np.zeros((3, 7))), (np.zeros((2, 6)), np.zeros((2, 6))),
    (np.full((1, 7), np.nan), np.zeros((1, 7))), (np.zeros(7), np.zeros(7)),
])
def test_bad_pairs_are_refused(starts, goals):
    with pytest.raises(ValueError):
        checked_pairs(starts, goals)
