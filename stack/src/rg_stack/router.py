"""The stack's own Zenoh router: a Python session in router mode.

Listens on ``tcp/127.0.0.1:7447`` by default (the port of a stock ``zenohd``, which replaces
it under compose). Runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import threading

import zenoh

from rg_common.runtime import configure_logging, install_stop_signals
from rg_common.zconfig import DEFAULT_ROUTER_ENDPOINT, make_config

log = logging.getLogger("rg.router")


def router_config(listen: list[str] | None = None, config_file: str | None = None, extra: list[str] | None = None) -> zenoh.Config:
    return make_config(mode="router", listen=listen or [DEFAULT_ROUTER_ENDPOINT], config_file=config_file, extra=extra)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg-router", description="Local Zenoh router of the Roller Grasper stack")
    p.add_argument("--listen", "-l", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable (default: {DEFAULT_ROUTER_ENDPOINT})")
    p.add_argument("--config", "-c", default=None, metavar="FILE", help="zenoh JSON5 config file")
    p.add_argument("--cfg", action="append", default=None, metavar="KEY:JSON5", help="extra config entry")
    p.add_argument("--no-multicast-scouting", action="store_true",
                   help="accepted for zenohd compatibility (compose runs either): multicast scouting is always off here")
    p.add_argument("--log-level", default="INFO")
    args = p.parse_args(argv)
    configure_logging("router", args.log_level)
    stop = threading.Event()
    install_stop_signals(stop)
    try:
        session = zenoh.open(router_config(args.listen, args.config, args.cfg))
    except zenoh.ZError as e:
        log.error("cannot start the router: %s", e)
        return 2
    try:
        log.info("router listening on %s", ", ".join(args.listen or [DEFAULT_ROUTER_ENDPOINT]))
        stop.wait()
    finally:
        session.close()
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
