"""``rg-hand-emulator``: the hand as hardware, over two pseudo-terminals, moved by MuJoCo."""

from __future__ import annotations

import argparse
import sys

from rg_common import hardware as hw
from rg_common.objects import OBJECT_NAMES
from rg_common.runtime import run_service, service_arg_parser

from .app import SERVICE, EmulatorConfig, run
from .hand import Faults

SWITCH_INTERVAL_S = 2e-4
"""The I/O threads must answer within a fraction of a millisecond: switch the GIL often."""


def build_parser() -> argparse.ArgumentParser:
    p = service_arg_parser(SERVICE, "Emulated Roller Grasper V3 hardware: a Dynamixel bus and the Teensy roller board "
                                    "on pseudo-terminals, moved by the MuJoCo model")
    g = p.add_argument_group("emulator")
    g.add_argument("--hw-config", default=None, help="hardware config (TOML) whose calibration the emulated hand has")
    g.add_argument("--dynamixel-link", default=None, metavar="PATH", help="symlink to the Dynamixel bus pty")
    g.add_argument("--teensy-link", default=None, metavar="PATH", help="symlink to the Teensy pty")
    g.add_argument("--object", choices=OBJECT_NAMES, default="cube")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--drop-rate", type=float, default=0.0, help="share of replies not sent (default: %(default)s)")
    g.add_argument("--crc-error-rate", type=float, default=0.0, help="share of replies with a bad CRC (default: %(default)s)")
    g.add_argument("--boot-torque", action=argparse.BooleanOptionalAction, default=True,
                   help="servos power up with torque on, holding the initial grasp (default: on)")
    g.add_argument("--publish-object-pose", action=argparse.BooleanOptionalAction, default=True)
    return p


def main(argv: list[str] | None = None) -> int:
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    args = build_parser().parse_args(argv)
    try:
        hw_cfg = hw.load_config(args.hw_config)
    except hw.ConfigError as e:
        print(f"rg-hand-emulator: {e}", file=sys.stderr)
        return 2
    cfg = EmulatorConfig(args.object, args.dynamixel_link, args.teensy_link, publish_object_pose=args.publish_object_pose,
                         boot_torque=args.boot_torque, seed=args.seed)
    faults = Faults(args.drop_rate, args.crc_error_rate, seed=args.seed)
    return run_service(SERVICE, args, lambda node: run(node, cfg, hw_cfg, faults))


if __name__ == "__main__":
    raise SystemExit(main())
