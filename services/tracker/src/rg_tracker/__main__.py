"""rg-tracker: the object pose tracker service."""

from __future__ import annotations

from rg_common.runtime import run_service, service_arg_parser

from .app import add_args, make_body


def main(argv: list[str] | None = None) -> int:
    p = service_arg_parser("tracker", "Publishes the fused object pose on rg/<hand>/state/object_pose")
    add_args(p)
    args = p.parse_args(argv)
    return run_service("tracker", args, make_body(args))


if __name__ == "__main__":
    raise SystemExit(main())
