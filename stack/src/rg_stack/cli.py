"""``rg``: the umbrella command of the Roller Grasper stack.

Subcommands:
  demo    the main job: one manipulation in the simulated stack, summary, recording
  eval    the paper's ablation in simulation (conditions 1-3, objects A-E)
  lab     the offline work: datagen, train, card, fresh, baseline, studies (rg lab --help)
  up      start the local stack (router, recorder, services) until Ctrl-C / SIGTERM
  keys    print the key-expressions of a hand
  view    open a recording in the Rerun viewer (native, web, or a headless screenshot)
  manipulate / plan / reset   clients of srv/manipulate, srv/plan, srv/sim/reset
"""

from __future__ import annotations

import argparse
import logging
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import threading

import zenoh

from rg_common import codec, keys
from rg_common.errors import MessageError
from rg_common.messages import ErrorReply, SwapReply, SwapRequest
from rg_common.runtime import configure_logging, install_stop_signals
from rg_common.zconfig import DEFAULT_ROUTER_ENDPOINT, make_config

from rg_lab import cli as lab_cli
from rg_lab.eval import evaluate

from . import clients, demo, secure, view
from .launcher import (
    BACKEND_SERVICES,
    ROUTER,
    SERVICE_MODULES,
    TRACKING_MODES,
    HardwarePorts,
    Stack,
    backend_args,
    endpoint_taken,
    plan_stack,
)

log = logging.getLogger("rg")


def _csv(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


def secure_args(cert_dir: pathlib.Path, services: list[str]) -> dict[str, list[str]]:
    """Extra arguments of every process under ``rg up --secure DIR`` (pure)."""
    extra: dict[str, list[str]] = {ROUTER: ["--config", str(secure.router_config_template())]}
    for entry in secure.router_entries(cert_dir):
        extra[ROUTER] += ["--cfg", entry]
    for name in services:
        extra[name] = [a for e in secure.tls_client_entries(cert_dir, secure.SERVICE_ROLES[name]) for a in ("--cfg", e)]
    return extra


def cmd_up(args: argparse.Namespace) -> int:
    configure_logging("rg-up", args.log_level)
    if args.secure is not None:
        if args.listen != DEFAULT_ROUTER_ENDPOINT and not args.listen.startswith("tls/"):
            print(f"rg up: --secure listens on TLS only; --listen {args.listen} is not a tls/ endpoint", file=sys.stderr)
            return 2
        if args.listen == DEFAULT_ROUTER_ENDPOINT:
            args.listen = secure.SECURE_ENDPOINT
        try:
            secure.check_dir(pathlib.Path(args.secure))
        except FileNotFoundError as e:
            print(f"rg up: --secure: {e}", file=sys.stderr)
            return 2
    taken = endpoint_taken(args.listen)
    if taken:
        print(f"rg up: cannot start the router on {args.listen}: {taken}", file=sys.stderr)
        return 2
    run_dir = tempfile.mkdtemp(prefix=f"rg-{args.hand}-")
    ports = HardwarePorts(args.dynamixel_port, args.teensy_port, args.hw_config)
    try:
        watch = None if not args.view else ("native" if os.environ.get("DISPLAY") else "web")
        extra = backend_args(args.backend, run_dir, ports)
        try:
            plan = plan_stack(hand=args.hand, backend=args.backend, only=args.only, record=args.record, endpoint=args.listen,
                              extra_args=extra, view=watch, tracking=args.tracking)
            if args.secure is not None:
                for name, more in secure_args(pathlib.Path(args.secure), [n for n in plan.names if n != ROUTER]).items():
                    extra[name] = [*extra.get(name, ()), *more]
                plan = plan_stack(hand=args.hand, backend=args.backend, only=args.only, record=args.record,
                                  endpoint=args.listen, extra_args=extra, view=watch, tracking=args.tracking)
        except ValueError as e:
            print(f"rg up: {e}", file=sys.stderr)
            return 2
        return _run_up(args, plan, lambda b: backend_args(b, run_dir, ports))
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)


def _run_up(args: argparse.Namespace, plan, swap_args) -> int:
    stop = threading.Event()
    install_stop_signals(stop)
    print(f"rg up: hand {args.hand}, backend {args.backend}, router on {args.listen}; starting {', '.join(plan.names)}", flush=True)
    stack = Stack(plan, echo=lambda s: print(f"rg up: {s}", flush=True))
    stack.stop_event = stop
    stack.swap_backend_args = swap_args
    if getattr(args, "secure", None) is not None:
        stack.watcher_cfg = secure.tls_client_entries(pathlib.Path(args.secure), secure.LAUNCHER_ROLE)
    try:
        with stack:
            if getattr(args, "secure", None) is None:  # rg swap is not offered under --secure (no role may serve it)
                stack.serve_swap()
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


def cmd_swap(args: argparse.Namespace) -> int:
    """Ask a running ``rg up`` (srv/stack/swap) to change the hand backend."""
    req = SwapRequest(to=args.to, timeout_s=args.timeout)
    with zenoh.open(make_config(connect=[args.connect])) as s:
        replies = list(s.get(keys.srv_stack_swap(args.hand), payload=codec.encode(req), encoding=codec.MSGPACK_ENCODING,
                             timeout=args.timeout + 15.0))
    for r in replies:
        try:
            if r.ok is not None:
                rep = codec.decode(SwapReply, r.ok.payload.to_bytes())
                kept = ", ".join(f"{n} (pid {p})" for n, p in rep.kept)
                print(f"rg swap: {'ok' if rep.ok else 'FAILED'}: backend {rep.backend}; stopped {', '.join(rep.stopped) or '-'}; "
                      f"started {', '.join(rep.started)}; kept {kept}" + (f"; {rep.detail}" if rep.detail else ""))
                return 0 if rep.ok else 1
            err = codec.decode(ErrorReply, r.err.payload.to_bytes())
            print(f"rg swap: refused: {err.error}: {err.detail}", file=sys.stderr)
            return 1
        except MessageError:
            print(f"rg swap: unexpected reply {r!r}", file=sys.stderr)
            return 1
    print(f"rg swap: no running 'rg up' answers {keys.srv_stack_swap(args.hand)} on {args.connect}", file=sys.stderr)
    return 1


def cmd_hand(args: argparse.Namespace) -> int:
    """``rg hand scan``: rg-hand-io's scan (a separate process: the stack imports no service)."""
    argv = [sys.executable, "-m", "rg_hand_io", "scan"]
    for flag, v in (("--dynamixel-port", args.dynamixel_port), ("--teensy-port", args.teensy_port), ("--hw-config", args.hw_config)):
        if v:
            argv += [flag, v]
    if args.all_bauds:
        argv.append("--all-bauds")
    return subprocess.call(argv)


def cmd_certs(args: argparse.Namespace) -> int:
    if args.days < 1:
        print("rg certs: --days must be at least 1", file=sys.stderr)
        return 2
    try:
        written = secure.make_certs(pathlib.Path(args.out), days=args.days)
    except (FileExistsError, OSError) as e:
        print(f"rg certs: {e}", file=sys.stderr)
        return 1
    print(f"rg certs: wrote {len(written)} files to {args.out} (CA, {len(secure.ROLES)} roles: {', '.join(secure.ROLES)}); "
          f"start the stack with: rg up --secure {args.out}")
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
                    help="; ".join(f"{b}: {', '.join(v)}" for b, v in BACKEND_SERVICES.items()))
    up.add_argument("--dynamixel-port", default=None, help="hardware: the servos' USB adapter (default: the config's)")
    up.add_argument("--teensy-port", default=None, help="hardware: the Teensy (default: the config's)")
    up.add_argument("--hw-config", default=None, metavar="FILE.toml", help="hardware/emulated: calibration and settings")
    up.add_argument("--only", type=_csv, default=None, metavar="NAME,...",
                    help=f"start only these services (plus the router); known: {', '.join(sorted(SERVICE_MODULES))}")
    up.add_argument("--record", default=None, metavar="FILE.rrd", help="also run the recorder, writing this Rerun file")
    up.add_argument("--view", action="store_true",
                    help="watch live: a native Rerun viewer when a display exists, else the web viewer "
                         "(http://127.0.0.1:9090, printed by the recorder)")
    up.add_argument("--tracking", choices=TRACKING_MODES, default="truth",
                    help="truth: the sim publishes the true object pose; tags-imu: the sim publishes camera images and IMU "
                         "samples instead and the tracker fuses them into state/object_pose (default: %(default)s)")
    up.add_argument("--listen", default=DEFAULT_ROUTER_ENDPOINT, metavar="ENDPOINT",
                    help="router endpoint (default: %(default)s; with --secure: tls/localhost:7447); "
                         "rg up refuses to start when the port is taken")
    up.add_argument("--secure", default=None, metavar="DIR",
                    help="mutual TLS + ACL by certificate name with the certificates of 'rg certs --out DIR': the router "
                         "listens on tls/localhost:7447 only, each service connects with its role's certificate, clients "
                         "need DIR/client.json5 (rg manipulate --config DIR/client.json5); rg swap is not served")
    up.add_argument("--alive-timeout", type=float, default=60.0, metavar="S", help="seconds to wait for every service's token")
    up.add_argument("--log-level", default="INFO")
    up.set_defaults(func=cmd_up)

    sw = sub.add_parser("swap", help="change the hand backend of a running rg up (controller and planner keep running)")
    sw.add_argument("--to", choices=("sim", "emulated", "hardware"), required=True)
    sw.add_argument("--hand", default=keys.DEFAULT_HAND)
    sw.add_argument("--connect", default=DEFAULT_ROUTER_ENDPOINT, metavar="ENDPOINT")
    sw.add_argument("--timeout", type=float, default=60.0, help="seconds for the new backend to come alive")
    sw.set_defaults(func=cmd_swap)

    hd = sub.add_parser("hand", help="the real hand: rg hand scan lists the servos and the Teensy that answer")
    hd.add_argument("action", choices=("scan",))
    hd.add_argument("--dynamixel-port", default=None)
    hd.add_argument("--teensy-port", default=None)
    hd.add_argument("--hw-config", default=None)
    hd.add_argument("--all-bauds", action="store_true")
    hd.set_defaults(func=cmd_hand)

    ce = sub.add_parser("certs", help="make a CA and one certificate per role for rg up --secure",
                        description="Write DIR/ca.pem (+ ca.key), DIR/<role>.pem + DIR/<role>.key (common name = role) and "
                                    f"DIR/<role>.json5 (a Zenoh client config) for the roles {', '.join(secure.ROLES)}; the "
                                    "router's certificate is valid for localhost and 127.0.0.1. Keys are written mode 0600.")
    ce.add_argument("--out", required=True, metavar="DIR", help="directory to write (must not hold a ca.pem yet)")
    ce.add_argument("--days", type=int, default=secure.VALID_DAYS, help="validity (default: %(default)s days)")
    ce.set_defaults(func=cmd_certs)

    k = sub.add_parser("keys", help="print the key-expressions of a hand")
    k.add_argument("--hand", default=keys.DEFAULT_HAND)
    k.set_defaults(func=cmd_keys)
    lab = sub.add_parser("lab", help="the offline work: datagen, train, card, eval, studies (rg lab --help)",
                         add_help=False)
    lab.add_argument("lab_args", nargs=argparse.REMAINDER)
    lab.set_defaults(func=lambda a: lab_cli.main(a.lab_args))
    demo.register(sub)
    evaluate.register(sub)
    clients.register(sub)
    view.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["lab"]:  # its own tree: every flag after `lab` is the lab command's
        return lab_cli.main(argv[1:])
    if argv[:1] == ["eval"] and "--steps" in argv[1:]:  # the primitive-step benchmark has its own options
        from rg_lab.eval import primitive_steps

        rest = argv[1:]
        rest.remove("--steps")
        return primitive_steps.main(rest)
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
