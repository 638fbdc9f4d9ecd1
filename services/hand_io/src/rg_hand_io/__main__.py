"""``rg-hand-io``: the bridge to the real hand (Dynamixel servos + Teensy roller board).

    rg-hand-io --hw-config hand.toml [--dynamixel-port P] [--teensy-port P]   run the bridge
    rg-hand-io --write-config hand.toml                                     write the template
    rg-hand-io scan [--dynamixel-port P] [--teensy-port P] [--all-bauds]    list what answers
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from rg_common import hardware as hw
from rg_common.runtime import run_service, service_arg_parser

from .app import SERVICE, run
from .devices import DeviceError, probe_teensy, scan_dynamixel

EXIT_NO_HAND = 3
SWITCH_INTERVAL_S = 2e-4
"""The SDK busy-polls the port: switch the GIL often so Zenoh's callbacks are not starved."""


def build_parser() -> argparse.ArgumentParser:
    p = service_arg_parser(SERVICE, "Bridge to the real Roller Grasper V3: Dynamixel servos (dynamixel-sdk) and the "
                                    "Teensy roller board (pyserial), speaking the same keys as the sim")
    g = p.add_argument_group("hardware")
    g.add_argument("--hw-config", default=None, metavar="FILE.toml", help="hardware config / calibration (default: built-in)")
    g.add_argument("--write-config", default=None, metavar="FILE.toml", help="write the commented template and exit")
    g.add_argument("--dynamixel-port", default=None, help="override the config's Dynamixel port")
    g.add_argument("--teensy-port", default=None, help="override the config's Teensy port")
    g.add_argument("--latency-timer-ms", type=int, default=None, help="override the config's dynamixel.latency_timer_ms")
    g.add_argument("--teensy-timeout-ms", type=float, default=None, help="override the config's teensy.reply_timeout_ms")
    g.add_argument("--fault-after-s", type=float, default=None, help="override the config's loop.fault_after_s")
    g.add_argument("--start-timeout-s", type=float, default=10.0,
                   help="exit (code 3) when the hand has not answered for this long after start (default: %(default)s s)")
    return p


def scan_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="rg-hand-io scan", description="List the Dynamixel servos and the Teensy that answer")
    p.add_argument("--hw-config", default=None)
    p.add_argument("--dynamixel-port", default=None)
    p.add_argument("--teensy-port", default=None)
    p.add_argument("--all-bauds", action="store_true", help="try every Dynamixel baud, not only the config's")
    args = p.parse_args(argv)
    try:
        cfg = hw.load_config(args.hw_config).with_ports(args.dynamixel_port, args.teensy_port)
    except hw.ConfigError as e:
        print(f"rg hand scan: {e}", file=sys.stderr)
        return 2
    code = 0
    bauds = sorted(hw.BAUD_REGISTER) if args.all_bauds else [cfg.dynamixel.baud]
    try:
        found = scan_dynamixel(cfg.dynamixel.port, bauds, cfg.dynamixel.latency_timer_ms)
        print(f"dynamixel {cfg.dynamixel.port}: {len(found)} servo(s)")
        by_id = {s.id: s.joint for s in cfg.dynamixel.servos}
        for baud, i, model, fw in found:
            name = "XM430-W350" if model == hw.XM430_W350_MODEL else f"model {model}"
            print(f"  id {i:3d}  {name}  firmware {fw}  {baud} baud  config: {by_id.get(i, '-')}")
        missing = sorted(set(by_id) - {i for _, i, _, _ in found})
        if missing:
            print(f"  missing from the config: {', '.join(f'{by_id[i]} (id {i})' for i in missing)}")
            code = 1
    except DeviceError as e:
        print(f"dynamixel {cfg.dynamixel.port}: {e}")
        code = 1
    try:
        ack = probe_teensy(cfg)
        print(f"teensy {cfg.teensy.port}: protocol {ack.version}, firmware {ack.fw_major}.{ack.fw_minor}, "
              f"{ack.n_channels} channels, watchdog {ack.watchdog_ms} ms")
    except DeviceError as e:
        print(f"teensy {cfg.teensy.port}: {e}")
        code = 1
    return code


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    if argv[:1] == ["scan"]:
        return scan_main(argv[1:])
    args = build_parser().parse_args(argv)
    if args.write_config:
        Path(args.write_config).write_text(hw.template())
        print(f"wrote {args.write_config}")
        return 0
    try:
        cfg = hw.load_config(args.hw_config).with_ports(args.dynamixel_port, args.teensy_port)
        if args.latency_timer_ms is not None:
            cfg = replace(cfg, dynamixel=replace(cfg.dynamixel, latency_timer_ms=args.latency_timer_ms))
        if args.teensy_timeout_ms is not None:
            cfg = replace(cfg, teensy=replace(cfg.teensy, reply_timeout_ms=args.teensy_timeout_ms))
        if args.fault_after_s is not None:
            cfg = replace(cfg, loop=replace(cfg.loop, fault_after_s=args.fault_after_s))
        hw.validate(cfg)
    except hw.ConfigError as e:
        print(f"rg-hand-io: {e}", file=sys.stderr)
        return 2
    why: list[str] = []
    code = run_service(SERVICE, args, lambda node: why.append(run(node, cfg, args.start_timeout_s)))
    if code == 0 and why and why[0]:
        print(f"rg-hand-io: {why[0]}", file=sys.stderr)
        return EXIT_NO_HAND
    return code


if __name__ == "__main__":
    raise SystemExit(main())
