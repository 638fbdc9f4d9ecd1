"""Every message type through Mapper + RerunWriter into an .rrd, read back with RrdReader."""

from __future__ import annotations

import math

from rg_common import codec, keys
from rg_common import messages as m
from rg_common.geometry import Pose
from rg_common.hand import JOINT_NAMES
from rg_recorder.core import Mapper
from rg_recorder.writer import RerunWriter, SinkOptions, open_recording

from tests.recorder.rrd import NS_PER_S, read_rrd

HAND = "rg3"
T0 = 1_700_000_000.0
H = math.sqrt(0.5)
POSE = Pose((0.001, -0.002, 0.003), (H, 0.0, 0.0, H))


def test_all_types_round_trip(tmp_path):
    out = tmp_path / "w.rrd"
    samples = [
        (keys.cmd_joints(HAND), m.JointCommand(T0 + 1, ("A_pivot", "D_base"), (0.5, 0.01), (0.1, 0.0))),
        (keys.cmd_joints(HAND), m.JointCommand.full(T0 + 2, [0.0] * 12)),
        (keys.state_object_pose_truth(HAND), m.ObjectPose(T0 + 3, POSE, "sim_truth")),
        (keys.event_manipulate(HAND), m.ProgressEvent(T0 + 4, "done", 3, 3, 0.001, 0.02, 300, "success")),
        (keys.event_plan(HAND), m.PlanEvent(T0 + 5, True, (Pose.identity(), POSE), ((0, 0, 0), (0.01, 0, 0), (0, 0.01, 0)), (-1, 0, 0))),
        (keys.event_plan(HAND), m.PlanEvent(T0 + 6, False, (), ((0, 0, 0),), (-1,))),
        (keys.event_log("sim", HAND), m.LogEvent(T0 + 7, "warning", "slow step")),
    ]
    rec = open_recording("rg_test", "writer-test", SinkOptions(out=str(out)))
    writer = RerunWriter(rec)
    mapper = Mapper(HAND)
    try:
        writer.write([mapper.map_sample(k, codec.encode(msg), T0 + 100 + i) for i, (k, msg) in enumerate(samples)])
        writer.write([mapper.map_liveliness(keys.alive("sim", HAND), True, T0 + 200)])
    finally:
        writer.close()

    _, ents = read_rrd(out)
    cmd = ents[f"/{keys.cmd_joints(HAND)}/position"]
    assert cmd.rows == 2 and cmd.series_names == list(JOINT_NAMES)
    assert cmd.stamps_ns == [int((T0 + 1) * NS_PER_S), int((T0 + 2) * NS_PER_S)]
    assert ents[f"/{keys.cmd_joints(HAND)}/velocity"].rows == 1
    truth = f"/{keys.state_object_pose_truth(HAND)}"
    assert ents[truth].rows == 1 and ents[f"{truth}/shape"].rows == 1
    prog = f"/{keys.event_manipulate(HAND)}"
    assert "done" in ents[prog].texts[0] and ents[f"{prog}/pos_error_m"].scalars == [0.001]
    plan = f"/{keys.event_plan(HAND)}"
    assert ents[plan].rows == 2 and "Points3D:positions" in ents[f"{plan}/tree/nodes"].components
    assert ents[f"{plan}/tree/edges"].rows == 2 and ents[f"{plan}/path"].rows == 2
    assert ents[f"/{keys.event_log('sim', HAND)}"].texts == ["slow step"]
    assert ents[f"/{keys.alive('sim', HAND)}"].stamps_ns == [int((T0 + 200) * NS_PER_S)]
