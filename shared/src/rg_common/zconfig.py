"""Zenoh session configuration in the style of the zenoh-python examples.

Precedence (lowest first): built-in defaults, the file named by ``--config`` or by the
``ZENOH_CONFIG`` environment variable, then the flags ``--mode``, ``--connect``, ``--listen``,
``--cfg KEY:JSON5``. Defaults: client mode connected to the stack's router at
``tcp/127.0.0.1:7447``, multicast scouting off, retrying the router for a while at start.
"""

from __future__ import annotations

import argparse
import json
import os

import zenoh

DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
ENV_CONFIG = "ZENOH_CONFIG"
ENV_CONNECT = "RG_ZENOH_CONNECT"
"""Comma-separated endpoints that replace the default router endpoint (used by compose)."""
CONNECT_TIMEOUT_MS = 10_000
"""How long a client waits for its router at start before giving up."""
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
"""How often a client retries its router once the link is lost (zenoh's default backs off to
4 s; measured with tests/deploy/test_faults.py: services back 3.0 s after a router restart with
the default, 1.9 s with this, the new router's own start included)."""
MODES = ("peer", "client", "router")


def add_zenoh_args(parser: argparse.ArgumentParser, default_mode: str = "client") -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--mode", "-m", choices=MODES, default=None, help=f"zenoh session mode (default: {default_mode})")
    g.add_argument("--connect", "-e", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to connect to, repeatable (default: {DEFAULT_ROUTER_ENDPOINT}, or ${ENV_CONNECT})")
    g.add_argument("--listen", "-l", action="append", default=None, metavar="ENDPOINT", help="endpoint to listen on, repeatable")
    g.add_argument("--config", "-c", default=None, metavar="FILE", help=f"zenoh JSON5 config file (default: ${ENV_CONFIG})")
    g.add_argument("--cfg", action="append", default=None, metavar="KEY:JSON5", help="extra config entry, e.g. 'scouting/multicast/enabled:true'")
    parser.set_defaults(zenoh_default_mode=default_mode)


def config_from_args(args: argparse.Namespace) -> zenoh.Config:
    return make_config(
        mode=args.mode or getattr(args, "zenoh_default_mode", "client"),
        connect=args.connect,
        listen=args.listen,
        config_file=args.config,
        extra=args.cfg,
    )


def make_config(
    mode: str = "client",
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    config_file: str | None = None,
    extra: list[str] | None = None,
) -> zenoh.Config:
    """Build a session config; see the module docstring for the precedence."""
    if mode not in MODES:
        raise ValueError(f"unknown zenoh mode {mode!r}; use one of {MODES}")
    path = config_file or os.environ.get(ENV_CONFIG)
    from_file = bool(path)
    cfg = zenoh.Config.from_file(path) if path else zenoh.Config()
    if not from_file:
        cfg.insert_json5("scouting/multicast/enabled", "false")
        if connect is None and mode != "router":
            env = os.environ.get(ENV_CONNECT)
            connect = [e for e in env.split(",") if e] if env else [DEFAULT_ROUTER_ENDPOINT]
    cfg.insert_json5("mode", json.dumps(mode))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
        if mode == "client":
            cfg.insert_json5("connect/timeout_ms", json.dumps({"client": CONNECT_TIMEOUT_MS}))
            cfg.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    for item in extra or ():
        key, sep, value = item.partition(":")
        if not sep:
            raise ValueError(f"--cfg expects KEY:JSON5, got {item!r}")
        cfg.insert_json5(key, value)
    return cfg
