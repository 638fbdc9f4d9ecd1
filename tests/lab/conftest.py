"""The learning tests run torch on one thread (root ``conftest.py``: ``one_torch_thread``)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="package")
def _one_torch_thread(one_torch_thread):
    yield
