"""``benchmarks/contact_agreement.py``: the controller's contacts against MuJoCo's."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from rg_lab.eval import primitive_steps as ps

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "contact_agreement.py"
_spec = importlib.util.spec_from_file_location("contact_agreement", _PATH)
ca = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ca)


def test_column_medians_skip_missing_contacts():
    x = np.array([[1.0, np.nan, 3.0, np.nan], [3.0, np.nan, 5.0, 2.0], [2.0, np.nan, np.nan, np.nan]])
    out = ca._column_medians(x)
    assert out[0] == 2.0 and math.isnan(out[1]) and out[2] == 4.0 and out[3] == 2.0


@pytest.mark.slow
def test_the_cube_contacts_agree_with_the_sims():
    """Both the shape model and MuJoCo compute the contact between a roller sphere and the same
    box, so in a grasp of the cube (every roller loaded: the sim's grasp accepts no other) they
    must agree to within the contact's penetration (sub-millimetre) and a few degrees, and no
    roller may be without contact in the first steps of a shift."""
    from rg_sim.sim import HandSim

    (case,) = ps.draw_cases("cube", 1, 7, math.radians(11), 0.006)
    row = ca.trace_case(HandSim("cube"), "cube", case, "trans", 5)
    assert row["grasp_ok"] and row["steps"] == 5
    assert row["no_contact_steps"] == [0, 0, 0, 0]
    assert max(row["dist_mm_median"]) < 1.0, row
    assert max(row["angle_deg_median"]) < 3.0, row
    assert min(row["forces_after_first_step_n"]) > 0.05
