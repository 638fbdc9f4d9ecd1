"""Key-expressions of the stack: the only module where key strings are spelled.

Contract keys (DESIGN.md section 3) and the project's own keys, all under ``rg/<hand>/``.
"""

from __future__ import annotations

import re

PREFIX = "rg"
DEFAULT_HAND = "rg3"
_HAND_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


def _check_hand(hand: str) -> str:
    if not _HAND_RE.match(hand):
        raise ValueError(f"invalid hand id {hand!r}: use letters, digits, '_' or '-'")
    return hand


def root(hand: str = DEFAULT_HAND) -> str:
    return f"{PREFIX}/{_check_hand(hand)}"


def all_keys(hand: str = DEFAULT_HAND) -> str:
    """Everything of one hand, e.g. for the recorder: ``rg/<hand>/**``."""
    return f"{root(hand)}/**"


# --- contract keys
def cmd_joints(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/cmd/joints"


def state_rollers(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/state/rollers"


def state_object_pose(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/state/object_pose"


def srv_plan(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/srv/plan"


def srv_manipulate(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/srv/manipulate"


def srv_manipulate_cancel(hand: str = DEFAULT_HAND) -> str:
    """``CancelRequest`` -> ``CancelReply``: end the running manipulation, hold (controller)."""
    return f"{root(hand)}/srv/manipulate/cancel"


def srv_sim_reset(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/srv/sim/reset"


def cmd_stop(hand: str = DEFAULT_HAND) -> str:
    """E-stop: ``StopCommand`` stop (every motor holds, motion refused) or resume."""
    return f"{root(hand)}/cmd/stop"


def alive(service: str, hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/alive/{_check_hand(service)}"


def alive_all(hand: str = DEFAULT_HAND) -> str:
    return f"{root(hand)}/alive/*"


# --- project keys
def state_object_pose_truth(hand: str = DEFAULT_HAND) -> str:
    """The simulator's ground-truth object pose (never published by hardware)."""
    return f"{root(hand)}/state/sim/object_pose_truth"


def state_camera_image(hand: str = DEFAULT_HAND) -> str:
    """Camera frames for the tracker (JPEG + intrinsics), from the real camera or the sim."""
    return f"{root(hand)}/state/camera/image"


def state_camera_tags(hand: str = DEFAULT_HAND) -> str:
    """The tags the tracker detected in each frame (below the image's key: Rerun overlays them)."""
    return f"{root(hand)}/state/camera/image/tags"


def state_imu(hand: str = DEFAULT_HAND) -> str:
    """The object's IMU samples (gyro, device orientation), from the device bridge or the sim."""
    return f"{root(hand)}/state/imu"


def event_manipulate(hand: str = DEFAULT_HAND) -> str:
    """Controller progress events (one per waypoint, termination)."""
    return f"{root(hand)}/event/controller/progress"


def event_plan(hand: str = DEFAULT_HAND) -> str:
    """Planner telemetry: the tree trace and the path of each answered query."""
    return f"{root(hand)}/event/planner/plan"


def event_log(service: str, hand: str = DEFAULT_HAND) -> str:
    """Human-readable status lines of a service (warnings such as 'holding: stale state')."""
    return f"{root(hand)}/event/{_check_hand(service)}/log"


def srv_emulator_faults(hand: str = DEFAULT_HAND) -> str:
    """The hand emulator: ``FaultRequest`` -> ``EmulatorStatus`` (inject faults from now on)."""
    return f"{root(hand)}/srv/emulator/faults"


def srv_emulator_status(hand: str = DEFAULT_HAND) -> str:
    """The hand emulator's counters and records (any payload -> ``EmulatorStatus``)."""
    return f"{root(hand)}/srv/emulator/status"


def srv_stack_swap(hand: str = DEFAULT_HAND) -> str:
    """A running ``rg up``: ``SwapRequest`` -> ``SwapReply`` (change the hand backend)."""
    return f"{root(hand)}/srv/stack/swap"


def service_of_alive_key(key: str) -> str:
    """``rg/rg3/alive/sim`` -> ``sim``."""
    return key.rsplit("/", 1)[-1]


def table(hand: str = DEFAULT_HAND) -> list[tuple[str, str]]:
    """(key, description) rows for the README and ``rg keys``."""
    return [
        (cmd_joints(hand), "put: JointCommand, controller -> hand_io or sim"),
        (state_rollers(hand), "put >= 100 Hz: RollerState, hand_io or sim -> all"),
        (state_object_pose(hand), "put >= 30 Hz: ObjectPose (fused), tracker (or sim without tracker) -> all"),
        (state_object_pose_truth(hand), "put: ObjectPose, simulator ground truth"),
        (state_camera_image(hand), "put 30 Hz: CameraImage (JPEG + intrinsics), camera or sim -> tracker"),
        (state_camera_tags(hand), "put per frame: TagDetections (ids, corners, used), tracker -> recorder"),
        (state_imu(hand), "put 100 Hz: ImuSample (gyro, orientation), IMU bridge or sim -> tracker"),
        (srv_plan(hand), "queryable: PlanRequest -> PlanReply (planner)"),
        (srv_manipulate(hand), "queryable: ManipulateRequest -> ManipulateReply (controller)"),
        (srv_manipulate_cancel(hand), "queryable: CancelRequest -> CancelReply (controller: end the running manipulation, hold)"),
        (srv_sim_reset(hand), "queryable: ResetRequest -> ResetReply (sim, hand emulator)"),
        (cmd_stop(hand), "put: StopCommand, e-stop (stop: every motor holds, motion refused) / resume (hand_io, sim, emulator, controller)"),
        (srv_emulator_faults(hand), "queryable: FaultRequest -> EmulatorStatus (hand emulator fault injection)"),
        (srv_emulator_status(hand), "queryable: -> EmulatorStatus (hand emulator counters)"),
        (srv_stack_swap(hand), "queryable: SwapRequest -> SwapReply (a running rg up changes the hand backend)"),
        (event_manipulate(hand), "put: ProgressEvent, controller progress"),
        (event_plan(hand), "put: PlanEvent, planner tree trace and path"),
        (f"{root(hand)}/event/<service>/log", "put: LogEvent, service status lines"),
        (f"{root(hand)}/alive/<service>", "liveliness token of every running service"),
    ]
