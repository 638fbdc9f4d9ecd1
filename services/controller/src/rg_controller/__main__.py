"""rg-controller: the aim-and-roll low-level controller service."""

from __future__ import annotations

from rg_common.runtime import run_service, service_arg_parser

from .app import ControllerApp, add_args, service_config_from_args


def main(argv: list[str] | None = None) -> int:
    p = service_arg_parser("controller", "Aim-and-roll controller: drives the held object to a goal pose (srv/manipulate)")
    add_args(p)
    args = p.parse_args(argv)
    cfg = service_config_from_args(args)
    return run_service("controller", args, lambda node: ControllerApp(node, cfg))


if __name__ == "__main__":
    raise SystemExit(main())
