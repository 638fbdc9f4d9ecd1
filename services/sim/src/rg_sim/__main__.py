"""``rg-sim``: the MuJoCo stand-in for the hand (same keys as hand_io)."""

from __future__ import annotations

import argparse

from rg_common.objects import OBJECT_NAMES
from rg_common.runtime import run_service, service_arg_parser

from .app import SERVICE, TRACKING_MODES, SimServiceConfig, run
from .mjcf import DEFAULT_TIMESTEP_S


def build_parser() -> argparse.ArgumentParser:
    p = service_arg_parser(SERVICE, "MuJoCo simulation of the Roller Grasper V3 speaking the hand_io contract")
    g = p.add_argument_group("sim")
    g.add_argument("--object", choices=OBJECT_NAMES, default="cube", help="object grasped at start (default: %(default)s)")
    g.add_argument("--rate-factor", type=float, default=1.0,
                   help="simulated seconds per wall second; 0 = as fast as possible (default: %(default)s, real time)")
    g.add_argument("--state-rate-hz", type=float, default=200.0, help="state/rollers rate in simulated time (default: %(default)s)")
    g.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP_S, help="physics step in s (default: %(default)s)")
    g.add_argument("--seed", type=int, default=0, help="seed of the initial reset (default: %(default)s)")
    g.add_argument("--publish-object-pose", action=argparse.BooleanOptionalAction, default=True,
                   help="also publish the true pose on state/object_pose, for running without a tracker (default: on)")
    g.add_argument("--tracking", choices=TRACKING_MODES, default="truth",
                   help="truth: the true pose on state/object_pose; tags-imu: publish camera images (state/camera/image) "
                        "and IMU samples (state/imu) for the tracker instead (default: %(default)s)")
    g.add_argument("--camera-rate-hz", type=float, default=30.0, help="simulated camera frame rate (default: %(default)s)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = SimServiceConfig(object_name=args.object, rate_factor=args.rate_factor, state_rate_hz=args.state_rate_hz,
                               publish_object_pose=args.publish_object_pose, timestep_s=args.timestep, seed=args.seed,
                               tracking=args.tracking, camera_rate_hz=args.camera_rate_hz)
    except ValueError as e:
        build_parser().error(str(e))
    return run_service(SERVICE, args, lambda node: run(node, cfg))


if __name__ == "__main__":
    raise SystemExit(main())
