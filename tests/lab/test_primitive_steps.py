"""``rg eval --steps``: a handful of primitive steps per object in the sim (the controller with
its default, shape-aware contact geometry), the unwanted-motion measure, and the command end
to end (resume, refusal of other settings)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rg_common.geometry import Pose, quat_from_axis_angle, quat_mul
from rg_lab.eval import primitive_steps as ps

SEED = 7
"""Neither the tuning (1) nor the reporting (2) set."""


def test_unwanted_motion_closed_forms():
    start = Pose.of([0.001, 0.002, -0.003], quat_from_axis_angle([0, 1, 1], 0.4))
    u = np.array([1.0, 0.0, 0.0])
    # a shift 2 mm too far and 3 mm sideways, turned by 5 deg
    end = Pose.of(start.position + [0.008, 0.003, 0.0], quat_mul(quat_from_axis_angle([0, 0, 1], math.radians(5)), start.quat))
    mm, deg = ps.unwanted_motion("trans", start, end, u, math.radians(11), 0.006)
    assert mm == pytest.approx(math.hypot(3.0, 2.0)) and deg == pytest.approx(5.0)
    # a turn about x by 13 deg (2 too far) plus 4 deg about z, moved 1 mm
    q = quat_mul(quat_from_axis_angle([0, 0, 1], math.radians(4)), quat_from_axis_angle(u, math.radians(13)))
    end = Pose.of(start.position + [0.0, 0.0, 0.001], quat_mul(q, start.quat))
    mm, deg = ps.unwanted_motion("rot", start, end, u, math.radians(11), 0.006)
    assert mm == pytest.approx(1.0)
    assert 4.0 < deg < 4.8  # hypot(~4, 2), the composition is not exactly additive


@pytest.mark.slow
def test_primitive_steps_in_the_sim():
    """One feasible start per object, an 11-degree turn and a 6 mm shift from it: 12 episodes.
    With seed 7 the controller reaches 11 of them (the mug's turn is stuck; the round-1
    controller of issue 13, without the stall-gated re-aim and the IK's torsion row, reached 10,
    the cube_w_opening turn being stuck too; the sphere model without the IK reached 9).
    Deterministic sim: a regression that costs one more episode fails the test, as does median
    unwanted motion above the issue's targets."""
    rows = []
    for obj in ps.OBJECTS:
        (case,) = ps.draw_cases(obj, 1, SEED, math.radians(11), 0.006, screen="sim")  # the cases the count was set on
        for kind in ps.KINDS:
            row = ps.run_case(case, kind, {}, math.radians(11), 0.006)
            assert row["grasp_ok"] and row["healthy"]
            rows.append(row)
    assert sum(r["success"] for r in rows) >= 11, [(r["key"], r["termination"]) for r in rows]
    assert np.median([r["unwanted_mm"] for r in rows]) < 2.0
    assert np.median([r["unwanted_deg"] for r in rows]) < 3.0


def test_drawn_cases_pass_the_shared_feasibility_test_and_the_sims_grasp():
    """The default screen: every start (as requested) and every goal passes the shared test,
    and the sim grasps the object at the start; the sim-only screen draws from the same stream
    but keeps poses the shared test refuses (seed 7's first rectangular2 start: the sim grasps
    the long bar where the shared test finds fingers B and the palm overlapping it fully open)."""
    from rg_common.contact_geometry import object_shape
    from rg_common.feasibility import grasp_feasibility

    shape = object_shape("rectangular2")
    (case,) = ps.draw_cases("rectangular2", 1, SEED, math.radians(11), 0.006)
    poses = [case["requested"]] + [g["goal"] for g in case["goals"].values()]
    assert set(case["goals"]) == set(ps.KINDS)
    for p in poses:
        assert grasp_feasibility(shape, Pose.of(p["pos_m"], p["quat_wxyz"])).ok
    (old,) = ps.draw_cases("rectangular2", 1, SEED, math.radians(11), 0.006, screen="sim")
    assert not grasp_feasibility(shape, Pose.of(old["requested"]["pos_m"], old["requested"]["quat_wxyz"])).ok
    with pytest.raises(ValueError):
        ps.draw_cases("cube", 1, SEED, math.radians(11), 0.006, screen="none")


@pytest.mark.slow
def test_command_resumes_and_refuses_other_settings(tmp_path):
    out = tmp_path / "steps"
    argv = ["--objects", "cube", "--kinds", "trans", "--starts", "1", "--seed", str(SEED), "--out", str(out)]
    assert ps.main(argv) == 0
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert [r["key"] for r in rows] == ["cube/trans/0"]
    assert ps.main(argv) == 0  # resumed: nothing new
    assert len((out / "results.jsonl").read_text().splitlines()) == 1
    assert ps.main(argv[:-2] + ["--set", "contact_ik=0", "--out", str(out)]) == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary[0]["object"] == "cube" and summary[0]["episodes"] == 1


def test_missing_cases_file_is_an_error_not_a_fresh_draw(tmp_path, capsys):
    """--cases names a file to reuse; a missing one must not be silently drawn and written."""
    missing = tmp_path / "nope" / "cases.json"
    assert ps.main(["--objects", "cube", "--starts", "1", "--cases", str(missing), "--out", str(tmp_path / "out")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not missing.exists()


def test_recorded_command_names_out_relative_to_the_working_directory(tmp_path, monkeypatch):
    """settings.json records the command a user reruns from the checkout: a folder under the
    working directory as a relative path (absolute or typed relative), one outside it as given."""
    monkeypatch.chdir(tmp_path)
    inside = str(tmp_path / "results" / "steps")
    assert ps.recorded_command(["--seed", "2", "--out", inside]) == "rg eval --steps --seed 2 --out results/steps"
    assert ps.recorded_command([f"--out={inside}", "--cases", "./c.json"]) == \
        "rg eval --steps --out=results/steps --cases c.json"
    assert ps.recorded_command(["--out", "/elsewhere/x"]) == "rg eval --steps --out /elsewhere/x"
    assert ps.recorded_command([]) == "rg eval --steps"
