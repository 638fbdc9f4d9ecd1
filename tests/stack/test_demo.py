"""The README's main command, as a user runs it (own router on a free port, short budget)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from rerun.chunk import RrdReader

from tests.zenoh_helpers import endpoint, free_port


@pytest.mark.slow
def test_rg_demo_succeeds_and_writes_a_recording(tmp_path):
    rrd = tmp_path / "demo.rrd"
    out = subprocess.run([sys.executable, "-m", "rg_stack", "demo", "--record", str(rrd), "--rate-factor", "2",
                          "--timeout-s", "60", "--listen", endpoint(free_port())],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "demo: SUCCESS (reached)" in out.stdout
    assert "(with the planner)" in out.stdout
    waypoints = [ln for ln in out.stdout.splitlines() if ln.strip().startswith("waypoint")]
    assert len(waypoints) >= 2, out.stdout  # the start and at least the goal, from srv/plan
    # each intermediate waypoint was reported live as reached or passed
    progress = [ln for ln in out.stdout.splitlines() if ln.startswith("demo: waypoint ")]
    assert len(progress) == len(waypoints) - 2, out.stdout
    # the summary's errors are within the success thresholds
    line = next(ln for ln in out.stdout.splitlines() if "errors:" in ln)
    pos_mm = float(line.split("position")[1].split("mm")[0])
    ori = float(line.split("orientation")[1].split("(")[0])
    assert pos_mm < 5.0 and ori < 0.05
    # the recording holds the streams of the run
    reader = RrdReader(str(rrd))
    paths = set()
    for chunk in reader.stream().to_chunks():
        paths.add(str(chunk.entity_path))
    assert {"/rg/rg3/state/rollers/position", "/rg/rg3/cmd/joints/position"} <= paths, sorted(paths)[:20]
    # one clock: commands are stamped within 10 ms after the state sample they answer (the
    # newest state stamped at or before it): a second clock would shift all of them. On 2 cores the
    # sim's state stream pauses now and then (gaps up to 340 ms seen in one run; single command
    # lags of 62-277 ms), so the median and p95 carry the check, not the maximum;
    # loaded runs recorded only 32 and (the suite beside a 2-process evaluation) 14 stamped
    # commands; a second clock shifts every one of them, so 10 are sample enough
    lag = command_lags_ms(rrd)
    assert len(lag) >= 10 and np.median(lag) < 10.0 and np.percentile(lag, 95) < 10.0, \
        (len(lag), np.median(lag), np.percentile(lag, 95), np.max(lag))
    # a person sees the hand, the object's shape and the plan as ghosts, laid out by a blueprint
    assert reader.blueprints(), "no blueprint in the recording"
    from tests.recorder.rrd import read_rrd

    _, ents = read_rrd(rrd, content="/**")
    assert ents["/scene/hand/rollers"].rows > 50 and ents["/scene/hand/roller_markers"].rows > 50
    assert "Mesh3D:vertex_positions" in ents["/rg/rg3/state/sim/object_pose_truth/shape"].components
    assert "Mesh3D:vertex_positions" in ents["/rg/rg3/event/planner/plan/ghosts/1/shape"].components


def command_lags_ms(rrd) -> np.ndarray:
    """Per command on the ``stamp`` timeline: its stamp minus the newest state stamp at or before it."""
    from tests.recorder.rrd import read_rrd

    _, ents = read_rrd(rrd)
    states = np.unique(np.array(ents["/rg/rg3/state/rollers/position"].stamps_ns, dtype=np.int64))
    cmds = np.array(ents["/rg/rg3/cmd/joints/position"].stamps_ns, dtype=np.int64)
    idx = np.searchsorted(states, cmds, side="right") - 1
    ok = idx >= 0
    return (cmds[ok] - states[idx[ok]]) / 1e6
