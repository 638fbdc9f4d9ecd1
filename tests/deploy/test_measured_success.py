"""The controller reports success only on a pose measured after its last joint command.

The sim supplies the hand (state/rollers, its own clock) but not the object pose
(``--no-publish-object-pose``); this test relays the sim's true pose to state/object_pose but
with a measurement stamp from before the motion began: the pose arrives fresh and is right,
yet none of it was measured after the controller's commands. Today's main
answered ``success: true, reached`` on it; the controller must answer ``unconfirmed``. The
same relay with the true stamps is judged a success (the check is not a blanket refusal).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from rg_common import codec, keys
from rg_common.geometry import Pose, quat_from_rotvec
from rg_common.messages import ManipulateReply, ManipulateRequest, ObjectPose, ResetReply, ResetRequest
from rg_stack.clients import call
from tests.zenoh_helpers import Liveliness, client, python_module, router, spawn, stop, wait_for

pytestmark = pytest.mark.slow

GOAL_DEG = 20.0


def _pose(deg: float) -> Pose:
    return Pose((0.0, 0.0, 0.0), tuple(quat_from_rotvec(np.radians([0.0, 0.0, deg]))))


@pytest.fixture(scope="module")
def controller():
    with router() as ep:
        procs = [spawn(python_module("rg_sim", "--connect", ep, "--no-publish-object-pose", "--log-level", "WARNING")),
                 spawn(python_module("rg_controller", "--connect", ep, "--log-level", "WARNING"))]
        try:
            with client(ep) as s:
                live = Liveliness(s, keys.alive_all())
                try:
                    assert wait_for(lambda: {keys.alive("controller"), keys.alive("sim")} <= set(live.present), 60.0), \
                        [p.poll() for p in procs]
                finally:
                    live.close()
                yield s
        finally:
            for p in procs:
                stop(p)


class Relay:
    """Re-publishes the sim's true pose on state/object_pose, its stamp either kept or frozen
    at a time before the motion (``old``)."""

    def __init__(self, s, old: bool):
        self.s, self.old_stamp = s, (time.time() - 5.0 if old else None)
        self.commands: list = []
        self._subs = [s.declare_subscriber(keys.state_object_pose_truth(), self._on_truth),
                      s.declare_subscriber(keys.cmd_joints(), lambda smp: self.commands.append(smp.payload.to_bytes()))]

    def _on_truth(self, smp) -> None:
        truth = codec.decode(ObjectPose, smp.payload.to_bytes())
        stamp = self.old_stamp if self.old_stamp is not None else truth.stamp_s
        self.s.put(keys.state_object_pose(), codec.encode(ObjectPose(stamp, truth.pose, "tracker")))

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


@pytest.mark.parametrize("old_stamps,expect_success", [(True, False), (False, True)])
def test_success_only_on_a_pose_measured_after_the_last_command(controller, old_stamps, expect_success):
    s = controller
    assert call(s, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity()), ResetReply, 60.0).ok
    relay = Relay(s, old_stamps)
    try:
        time.sleep(0.2)
        rep = call(s, keys.srv_manipulate(), ManipulateRequest("cube", _pose(GOAL_DEG), use_planner=False, timeout_s=20.0),
                   ManipulateReply, 40.0)
    finally:
        relay.close()
    commands = relay.commands
    assert commands, f"the controller never commanded: the check below would be vacuous ({rep})"
    assert rep.success is expect_success, rep
    assert rep.reason == ("reached" if expect_success else "unconfirmed"), rep
