"""Shared fixtures for the learned-classifier tests."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="package")
def _one_torch_thread():
    """One intra-op thread: on a small shared CI box, OpenMP threads spinning against other
    processes make tiny models ~10x slower than a single thread."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a planner dependency
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
