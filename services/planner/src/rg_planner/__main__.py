"""rg-planner: the high-level RRT planner service (rg/<hand>/srv/plan)."""

from __future__ import annotations

import sys

from rg_common.runtime import configure_logging, run_service, service_arg_parser

from .app import PlannerApp, add_args, provider_from_args, service_config_from_args
from .learn.registry import RUNTIME_TORCH, default_runtime
from .scoring import SOURCE_LEARNED, ProviderError

EXIT_NO_SCORER = 3
"""Exit code when the scorer cannot be set up (e.g. no trained model shipped)."""


def main(argv: list[str] | None = None) -> int:
    p = service_arg_parser("planner", "RRT planner with a reachability classifier: answers rg/<hand>/srv/plan")
    add_args(p)
    args = p.parse_args(argv)
    try:
        cfg = service_config_from_args(args)
    except ValueError as e:
        p.error(str(e))
    configure_logging("planner", args.log_level)
    if args.scorer == SOURCE_LEARNED and (args.runtime or default_runtime()) == RUNTIME_TORCH:
        from .learn.model import configure_inference

        try:
            configure_inference(args.torch_threads)
        except ValueError as e:
            p.error(str(e))
    # the scorer first: a missing model fails here, before any Zenoh session is opened
    try:
        provider = provider_from_args(args)
    except ProviderError as e:
        print(f"rg-planner: {e}", file=sys.stderr)
        return EXIT_NO_SCORER
    provider.warm_up()
    return run_service("planner", args, lambda node: PlannerApp(node, provider, cfg))


if __name__ == "__main__":
    raise SystemExit(main())
