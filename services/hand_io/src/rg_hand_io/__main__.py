"""rg-hand-io: bridge to the real hand (Dynamixel servos + Teensy roller board).

Not implemented yet: no issue has asked for the hardware drivers. The entry point exists so
that the layout and ``rg up --backend hardware`` are complete; it refuses to start, clearly.
"""

from __future__ import annotations

import sys

from rg_common.runtime import service_arg_parser


def main(argv: list[str] | None = None) -> int:
    p = service_arg_parser("hand_io", "Bridge to the real Roller Grasper V3 (NOT IMPLEMENTED YET)")
    p.add_argument("--dynamixel-port", default="/dev/ttyUSB0")
    p.add_argument("--teensy-port", default="/dev/ttyACM0")
    p.parse_args(argv)
    print("rg-hand-io: the hardware bridge is not implemented yet; run the simulated stack (rg up --backend sim)", file=sys.stderr)
    return 3


if __name__ == "__main__":
    raise SystemExit(main())
