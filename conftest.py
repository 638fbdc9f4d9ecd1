"""Fixtures shared by the whole suite (tests/...).

* ``sim``: one MuJoCo ``HandSim`` per test module (resetting it per test is cheap; compiling a
  model is not).
* ``zenoh_router``: an in-process Zenoh router on a free loopback port; yields its endpoint.
* ``one_torch_thread``: torch limited to one intra-op thread while a test package runs (on a
  small shared box, OpenMP threads spinning against other processes make tiny models ~10x
  slower); requested by the learning tests' own conftest.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def sim():
    from rg_sim.sim import HandSim

    return HandSim("cube")


@pytest.fixture
def zenoh_router():
    from tests.zenoh_helpers import router

    with router() as ep:
        yield ep


@pytest.fixture(scope="package")
def one_torch_thread():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
