"""The recorder as a real subprocess on real Zenoh traffic; the .rrd read back through Rerun's
own reader (``rerun.chunk.RrdReader``)."""

from __future__ import annotations

import pytest
import math
import subprocess
import time

import zenoh
from rg_common import codec, keys
from rg_common import messages as m
from rg_common.geometry import Pose
from rg_common.hand import JOINT_NAMES
from rg_recorder.app import PUT, Item, Recorder
from rg_recorder.writer import RerunWriter, SinkOptions, open_recording

from tests.recorder.rrd import NS_PER_S, read_rrd
from tests.zenoh_helpers import client, python_module, router, stop, wait_for

HAND = "rg3"
T0 = 1_750_000_000.0
N_ROLLERS = 60
M_POSES = 25
ROLLER_DT_S = 0.01
POSE_DT_S = 1.0 / 30.0
GARBAGE = [b"\xc1\xc1 not msgpack", b"{not json", codec.encode(m.LogEvent(T0, "info", "wrong type on this key"))]
UNKNOWN_KEY = "rg/rg3/state/mystery"
RECORDING_ID = "recorder-test"
STAMP_TOL_NS = 2_000  # float seconds since the epoch -> integer ns


def roller(i: int) -> m.RollerState:
    return m.RollerState(T0 + i * ROLLER_DT_S, tuple(0.001 * i + 0.01 * j for j in range(12)), tuple(-0.1 * j for j in range(12)))


def pose(i: int) -> m.ObjectPose:
    a = 0.01 * i
    return m.ObjectPose(T0 + i * POSE_DT_S, Pose((0.0001 * i, 0.0, 0.0), (math.cos(a), 0.0, 0.0, math.sin(a))), "tracker")


def close_to(got_ns: list[int], want_s: list[float]) -> bool:
    return len(got_ns) == len(want_s) and all(abs(g - w * NS_PER_S) <= STAMP_TOL_NS for g, w in zip(sorted(got_ns), sorted(want_s)))


@pytest.mark.slow
def test_recording_of_real_zenoh_traffic(tmp_path):
    out = tmp_path / "rec.rrd"
    log_path = tmp_path / "recorder.log"
    with router() as ep, client(ep) as s, open(log_path, "w") as log_file:
        proc = subprocess.Popen(python_module("rg_recorder", "--connect", ep, "--hand", HAND, "--out", str(out),
                                              "--recording-id", RECORDING_ID),
                                stdout=log_file, stderr=subprocess.STDOUT, start_new_session=True)
        pubs, token = [], None
        try:
            alive = lambda: any(r.ok for r in s.liveliness().get(keys.alive("recorder", HAND), timeout=1.0))
            assert wait_for(alive, 30.0, poll_s=0.1), log_path.read_text()
            block = zenoh.CongestionControl.BLOCK
            rollers = s.declare_publisher(keys.state_rollers(HAND), congestion_control=block)
            poses = s.declare_publisher(keys.state_object_pose(HAND), congestion_control=block)
            mystery = s.declare_publisher(UNKNOWN_KEY, congestion_control=block)
            pubs = [rollers, poses, mystery]
            # the token comes up before the subscriber: wait until the recorder matches
            assert wait_for(lambda: all(p.matching_status.matching for p in pubs), 10.0), log_path.read_text()
            token = s.liveliness().declare_token(keys.alive("testpub", HAND))
            t_start = time.time()
            for i in range(N_ROLLERS):
                rollers.put(codec.encode(roller(i)))
                if i < M_POSES:
                    poses.put(codec.encode(pose(i)))
            for g in GARBAGE:
                rollers.put(g)
            mystery.put(b"\x00\x01\x02")
            time.sleep(0.3)
            token.undeclare()
            token = None
            time.sleep(0.5)
            t_end = time.time()
            rc = stop(proc, timeout_s=20.0)
            assert rc == 0, log_path.read_text()
        finally:
            if token is not None:
                token.undeclare()
            for p in pubs:
                p.undeclare()
            stop(proc, timeout_s=5.0)

    recordings, ents = read_rrd(out)
    assert [r.recording_id for r in recordings] == [RECORDING_ID]
    base = "/" + keys.state_rollers(HAND)
    roller_stamps = [roller(i).stamp_s for i in range(N_ROLLERS)]
    for field in ("position", "velocity"):
        e = ents[f"{base}/{field}"]
        assert e.rows == N_ROLLERS, (field, e.rows)  # one row per message ...
        assert close_to(e.stamps_ns, roller_stamps)  # ... at its stamp_s
        assert e.series_names == list(JOINT_NAMES)   # ... one named series per joint
    position = ents[f"{base}/position"]
    assert position.scalars == [v for i in range(N_ROLLERS) for v in roller(i).position]  # published in order
    assert all(t_start * NS_PER_S <= a <= t_end * NS_PER_S for a in position.arrivals_ns)

    pbase = "/" + keys.state_object_pose(HAND)
    tf = ents[pbase]
    assert tf.rows == M_POSES and "Transform3D:quaternion" in tf.components
    assert tf.static_rows == 1  # the axes, once
    assert close_to(tf.stamps_ns, [pose(i).stamp_s for i in range(M_POSES)])
    assert ents[f"{pbase}/pos_m"].rows == M_POSES
    assert ents[f"{pbase}/shape"].rows == 1

    # garbage: logged as text on the key's own entity, one row each, never dropped
    bad = ents[base]
    assert bad.rows == len(GARBAGE) and all("invalid RollerState" in t for t in bad.texts), bad.texts
    assert any("c1 c1" in t for t in bad.texts)  # hex preview of the non-MessagePack payload
    unknown = ents["/" + UNKNOWN_KEY]
    assert unknown.rows == 1 and "unknown key" in unknown.texts[0] and "00 01 02" in unknown.texts[0]

    # liveliness: own token seen (history), the test's token appearing and vanishing
    assert any("recorder appeared" in t for t in ents["/" + keys.alive("recorder", HAND)].texts)
    assert [t.split(" (")[0] for t in ents["/" + keys.alive("testpub", HAND)].texts] == ["testpub appeared", "testpub vanished"]
    notes = ents["/" + keys.event_log("recorder", HAND)].texts
    assert notes[-1].startswith("stopped:") and f"{N_ROLLERS + M_POSES} ok" in notes[-1], notes


@pytest.mark.slow
def test_stop_deadline_counts_unwritten_samples(tmp_path):
    """In-process: a backlog that cannot be written before the stop deadline is counted and
    noted in the recording, and the file is still complete."""
    out = tmp_path / "deadline.rrd"
    with router() as ep, client(ep) as s:
        rec = open_recording("rg_test", "deadline", SinkOptions(out=str(out)))
        writer = RerunWriter(rec)
        recorder = Recorder(s, HAND, writer)
        try:
            recorder.start()
            payload = codec.encode(roller(0))
            for i in range(20_000):
                recorder._enqueue(Item(PUT, keys.state_rollers(HAND), payload, T0 + i))
            recorder.stop(drain_timeout_s=0.0)
        finally:
            writer.close()
    assert recorder.dropped_at_stop > 0
    _, ents = read_rrd(out)
    written = ents["/" + keys.state_rollers(HAND) + "/position"].rows
    assert written + recorder.dropped_at_stop == 20_000
    notes = ents["/" + keys.event_log("recorder", HAND)].texts
    assert any("not written" in t for t in notes) and notes[-1].endswith(f"{recorder.dropped_at_stop} dropped")
