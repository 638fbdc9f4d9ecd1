"""``rg``: the umbrella command of the Roller Grasper stack.

Subcommands:
  demo    the main job: one manipulation in the simulated stack, summary, recording
  eval    the paper's ablation in simulation (conditions 1-3, objects A-E)
  up      start the local stack (router, recorder, services) until Ctrl-C / SIGTERM
  keys    print the key-expressions of a hand
  manipulate / plan / reset   clients of srv/manipulate, srv/plan, srv/sim/reset
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading

from rg_common import keys
from rg_common.runtime import configure_logging, install_stop_signals
from rg_common.zconfig import DEFAULT_ROUTER_ENDPOINT

from . import clients, demo, evaluate
from .launcher import BACKEND_SERVICES, SERVICE_MODULES, Stack, plan_stack

log = logging.getLogger("rg")


def _csv(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


def cmd_up(args: argparse.Namespace) -> int:
    configure_logging("rg-up", args.log_level)
    try:
        plan = plan_stack(hand=args.hand, backend=args.backend, only=args.only, record=args.record, endpoint=args.listen)
    except ValueError as e:
        print(f"rg up: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    install_stop_signals(stop)
    print(f"rg up: hand {args.hand}, backend {args.backend}, router on {args.listen}; starting {', '.join(plan.names)}", flush=True)
    stack = Stack(plan, echo=lambda s: print(f"rg up: {s}", flush=True))
    stack.stop_event = stop
    try:
        with stack:
            if stack.wait_alive(args.alive_timeout):
                print("rg up: all services alive; Ctrl-C to stop", flush=True)
            elif not stop.is_set():
                return 1
            stack.supervise()
    except RuntimeError as e:  # ProcessExited, or the router never came up
        print(f"rg up: {e}", file=sys.stderr, flush=True)
        return 1
    print("rg up: stopped", flush=True)
    return 0


def cmd_keys(args: argparse.Namespace) -> int:
    width = max(len(k) for k, _ in keys.table(args.hand))
    for key, what in keys.table(args.hand):
        print(f"{key:<{width}}  {what}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rg", description="Roller Grasper V3 stack: rolling-contact in-hand manipulation in SE(3)")
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="start the local stack until Ctrl-C or SIGTERM",
                        description="Start the router and the services as separate processes; report their liveliness; "
                                    "stop all of them on Ctrl-C/SIGTERM. Nothing is restarted: if one exits, all stop.")
    up.add_argument("--hand", default=keys.DEFAULT_HAND, help="hand id (default: %(default)s)")
    up.add_argument("--backend", choices=sorted(BACKEND_SERVICES), default="sim",
                    help="sim: " + ", ".join(BACKEND_SERVICES["sim"]) + "; hardware: " + ", ".join(BACKEND_SERVICES["hardware"]))
    up.add_argument("--only", type=_csv, default=None, metavar="NAME,...",
                    help=f"start only these services (plus the router); known: {', '.join(sorted(SERVICE_MODULES))}")
    up.add_argument("--record", default=None, metavar="FILE.rrd", help="also run the recorder, writing this Rerun file")
    up.add_argument("--listen", default=DEFAULT_ROUTER_ENDPOINT, metavar="ENDPOINT", help="router endpoint (default: %(default)s)")
    up.add_argument("--alive-timeout", type=float, default=60.0, metavar="S", help="seconds to wait for every service's token")
    up.add_argument("--log-level", default="INFO")
    up.set_defaults(func=cmd_up)

    k = sub.add_parser("keys", help="print the key-expressions of a hand")
    k.add_argument("--hand", default=keys.DEFAULT_HAND)
    k.set_defaults(func=cmd_keys)
    demo.register(sub)
    evaluate.register(sub)
    clients.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["eval"] and "--steps" in argv[1:]:  # the primitive-step benchmark has its own options
        from . import primitive_steps

        rest = argv[1:]
        rest.remove("--steps")
        return primitive_steps.main(rest)
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
