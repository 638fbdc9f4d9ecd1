"""rg-tracker: the object pose tracker service, and its tools.

    rg-tracker [--source sim-truth|tags-imu] ...     the service
    rg-tracker tags --object cube --out tags.pdf     print the tags at true size
    rg-tracker calibrate-intrinsics ...              ChArUco board -> intrinsics JSON
    rg-tracker calibrate-extrinsics ...              palm tag -> camera pose JSON
"""

from __future__ import annotations

import sys

from rg_common.runtime import run_service, service_arg_parser

from . import calibrate, tagsheet
from .app import add_args, make_body

TOOLS = {"tags": tagsheet.main, "calibrate-intrinsics": calibrate.main_intrinsics, "calibrate-extrinsics": calibrate.main_extrinsics}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in TOOLS:
        return TOOLS[argv[0]](argv[1:])
    p = service_arg_parser("tracker", "Publishes the fused object pose on rg/<hand>/state/object_pose "
                                      f"(tools: rg-tracker {{{','.join(TOOLS)}}} --help)")
    add_args(p)
    args = p.parse_args(argv)
    return run_service("tracker", args, make_body(args))


if __name__ == "__main__":
    raise SystemExit(main())
