"""The controller issue's acceptance goals for the cube grasped at the workspace centre:
90 degrees about each of x, y and z, and 1 cm along each axis."""

import math

from rg_common.geometry import Pose, quat_from_axis_angle

ACCEPTANCE_GOALS = {
    "rot +x 90": Pose.of([0, 0, 0], quat_from_axis_angle([1, 0, 0], math.pi / 2)),
    "rot +y 90": Pose.of([0, 0, 0], quat_from_axis_angle([0, 1, 0], math.pi / 2)),
    "rot +z 90": Pose.of([0, 0, 0], quat_from_axis_angle([0, 0, 1], math.pi / 2)),
    "+1 cm x": Pose.of([0.01, 0, 0], [1, 0, 0, 0]),
    "+1 cm y": Pose.of([0, 0.01, 0], [1, 0, 0, 0]),
    "+1 cm z": Pose.of([0, 0, 0.01], [1, 0, 0, 0]),
}
