"""The tracker service over real Zenoh: the sim's camera and IMU in, fused poses out; bad input
logged; the controller holds on a stale pose."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from rg_common import codec, keys
from rg_common.geometry import Pose, quat_angle_between
from rg_common.messages import CameraImage, LogEvent, ManipulateRequest, ManipulateReply, ObjectPose, PoseQuality, RollerState
from rg_stack.clients import ServiceError, call

from tests.zenoh_helpers import Liveliness, client, python_module, router, spawn, stop, wait_for


def _collect(s, key, cls, into: list, lock: threading.Lock):
    def cb(sample):
        m = codec.decode(cls, sample.payload.to_bytes())
        with lock:
            into.append((time.monotonic(), m))

    return s.declare_subscriber(key, cb)


@pytest.mark.slow
def test_sim_camera_and_imu_make_fused_poses_and_bad_frames_are_logged():
    with router() as ep:
        procs = [spawn(python_module("rg_sim", "--connect", ep, "--tracking", "tags-imu", "--log-level", "WARNING")),
                 spawn(python_module("rg_tracker", "--connect", ep, "--source", "tags-imu", "--log-level", "WARNING"))]
        try:
            with client(ep) as s:
                lock = threading.Lock()
                poses, truth, logs = [], [], []
                subs = [_collect(s, keys.state_object_pose(), ObjectPose, poses, lock),
                        _collect(s, keys.state_object_pose_truth(), ObjectPose, truth, lock),
                        _collect(s, keys.event_log("tracker"), LogEvent, logs, lock)]
                try:
                    assert wait_for(lambda: len(poses) > 60, 60.0), [p.poll() for p in procs]
                    time.sleep(1.0)
                    with lock:
                        n_before = len(poses)
                        t_first, t_last = poses[0][0], poses[-1][0]
                    for _ in range(20):  # the tracker keeps only the newest frame: a sim frame may overtake one
                        bad = CameraImage(time.time(), 0, 848, 480, 616.9, 616.9, 423.5, 239.5, b"\xff\xd8 not a jpeg")
                        s.put(keys.state_camera_image(), codec.encode(bad))
                        time.sleep(0.01)
                    assert wait_for(lambda: any("not a decodable image" in m.text for _, m in logs), 5.0)
                    time.sleep(0.3)
                finally:
                    for sub in subs:
                        sub.undeclare()
            with lock:
                assert {m.source for _, m in poses} == {"tracker/tags-imu"}  # the sim no longer publishes the pose
                assert n_before / (t_last - t_first) >= 30.0
                truth_at = {round(m.stamp_s * 1e4): m.pose for _, m in truth}
                errs = [(np.linalg.norm(m.pose.position - truth_at[k].position), quat_angle_between(m.pose.quat, truth_at[k].quat))
                        for _, m in poses if (k := round(m.stamp_s * 1e4)) in truth_at]
                assert len(errs) > 30
                e = np.array(errs)
                assert np.median(e[:, 0]) < 1.5e-3 and math.degrees(np.median(e[:, 1])) < 1.0
                assert all(m.quality is not None for _, m in poses)
                # stale only where frames were missed (a loaded machine skips rendering frames): rare
                stale = [m.quality.stale for _, m in poses[5:]]
                assert sum(stale) <= 0.1 * len(stale), (sum(stale), len(stale))
                # the bad frame did not move the pose
                steps = [np.linalg.norm(b.pose.position - a.pose.position) for (_, a), (_, b) in zip(poses[n_before:], poses[n_before + 1:])]
                assert max(steps, default=0.0) < 1e-3
        finally:
            for p in procs:
                stop(p)


@pytest.mark.slow
def test_controller_holds_on_a_stale_pose():
    with router() as ep:
        ctl = spawn(python_module("rg_controller", "--connect", ep, "--log-level", "WARNING"))
        try:
            with client(ep) as s:
                live = Liveliness(s, keys.alive_all())
                assert wait_for(lambda: keys.alive("controller") in live.present, 30.0)
                live.close()
                stop_pub = threading.Event()
                stale = PoseQuality(0.0005, 0.003, True, 0.8, 0)

                def feed():
                    while not stop_pub.is_set():
                        now = time.time()
                        s.put(keys.state_rollers(), codec.encode(RollerState(now, (0.0,) * 12, (0.0,) * 12)))
                        s.put(keys.state_object_pose(), codec.encode(ObjectPose(now, Pose.identity(), "tracker/tags-imu", stale)))
                        time.sleep(0.01)

                t = threading.Thread(target=feed, daemon=True)
                t.start()
                logs: list = []
                sub = s.declare_subscriber(keys.event_log("controller"), lambda smp: logs.append(codec.decode(LogEvent, smp.payload.to_bytes())))
                try:
                    with pytest.raises(ServiceError) as e:
                        call(s, keys.srv_manipulate(), ManipulateRequest("cube", Pose.identity(), use_planner=False, timeout_s=3.0),
                             ManipulateReply, 20.0)
                    assert "flagged stale" in str(e.value)
                    assert any("holding: object pose flagged stale" in m.text for m in logs)
                finally:
                    stop_pub.set()
                    t.join()
                    sub.undeclare()
        finally:
            stop(ctl)
