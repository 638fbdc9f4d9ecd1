"""Timing of hand_io on the emulated hand (4 Mbps Dynamixel bus, Teensy link), all real
processes over a real router:

* the hand_io cycle rate (one Teensy exchange + SyncWrite + SyncRead), from its final stats;
* the ``state/rollers`` period seen by a subscriber: median, p99, and the p99 of
  |period - nominal| (nominal = 1 / loop.rate_hz);
* the command -> state round trip (a ``cmd/joints`` put until the first ``state/rollers``
  whose ``target`` shows it), against Zenoh's own Python ping/pong (a put to a pong process
  that puts back) measured in the same run, both paced at 100 Hz.

    uv run python benchmarks/bench_hand_io.py [--seconds 20]

Results: benchmarks/results/bench_hand_io.json (appended per run, with the machine).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rg_common import codec, hand, hardware as hw, keys  # noqa: E402
from rg_common.messages import JointCommand, RollerState  # noqa: E402
from tests.zenoh_helpers import client, python_module, router, spawn, stop, wait_for  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "bench_hand_io.json"
PONG = """
import sys, time, zenoh
from rg_common.zconfig import make_config
s = zenoh.open(make_config(connect=[sys.argv[1]]))
pub = s.declare_publisher("bench/pong", express=True)
sub = s.declare_subscriber("bench/ping", lambda smp: pub.put(smp.payload.to_bytes()))
print("ready", flush=True)
try:
    sys.stdin.read()
finally:
    sub.undeclare(); pub.undeclare(); s.close()
"""
PACE_S = 0.01


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(q * len(v)))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    cfg = hw.HardwareConfig()
    nominal = 1.0 / cfg.loop.rate_hz
    tmp = tempfile.mkdtemp(prefix="bench-hand-io-")
    dxl, teensy = os.path.join(tmp, "dxl"), os.path.join(tmp, "teensy")
    with router() as ep, client(ep) as s:
        emu = spawn(python_module("rg_sim.emulator", "--connect", ep, "--dynamixel-link", dxl, "--teensy-link", teensy))
        hio = spawn(python_module("rg_hand_io", "--connect", ep, "--dynamixel-port", dxl, "--teensy-port", teensy,
                                  "--latency-timer-ms", "4", "--teensy-timeout-ms", "10", "--fault-after-s", "1.0"))
        import subprocess
        pong = subprocess.Popen([sys.executable, "-c", PONG, ep], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        states: list[tuple[float, RollerState]] = []
        lock = threading.Lock()
        waiting: dict = {}

        def on_state(smp):
            t = time.perf_counter()
            m = codec.decode(RollerState, smp.payload.to_bytes())
            with lock:
                states.append((t, m))
                w = waiting.get("cmd")
                if w is not None and m.target is not None and abs(m.target[w[0]] - w[1]) < 1e-5:
                    waiting["cmd"] = None
                    waiting["rtt"].append(t - w[2])

        pongs: list[float] = []

        def on_pong(smp):
            t = time.perf_counter()
            sent = float(smp.payload.to_bytes().decode())
            pongs.append(t - sent)

        subs = [s.declare_subscriber(keys.state_rollers(), on_state), s.declare_subscriber("bench/pong", on_pong)]
        try:
            assert pong.stdout.readline().strip() == "ready"
            assert wait_for(lambda: len(states) > 300, 60.0), "hand_io never published"
            ping_pub = s.declare_publisher("bench/ping", express=True)
            cmd_pub = s.declare_publisher(keys.cmd_joints(), express=True)
            time.sleep(0.5)
            for _ in range(200):  # ping/pong first, then commands, same pacing
                ping_pub.put(repr(time.perf_counter()).encode())
                time.sleep(PACE_S)
            with lock:
                q = np.array(states[-1][1].target)
                n0 = len(states)
            waiting["rtt"] = []
            i = hand.JOINT_INDEX["A_roller"]
            step = 0.5 * cfg.loop.rate_limit["roller"] * nominal  # inside one cycle's rate limit
            t_end = time.monotonic() + args.seconds
            k = 0
            while time.monotonic() < t_end:
                k += 1
                q[i] += step if k % 2 else -step
                target = float(np.float32(hw.joint_to_channel(cfg.teensy.channels[tp_index(i)], q[i])))
                with lock:
                    waiting["cmd"] = (i, target, time.perf_counter())
                cmd_pub.put(codec.encode(JointCommand(time.time(), ("A_roller",), (q[i],))), encoding=codec.MSGPACK_ENCODING)
                time.sleep(PACE_S)
                if k % 10 == 0:
                    ping_pub.put(repr(time.perf_counter()).encode())
            with lock:
                window = [m.stamp_s for _, m in states[n0:]]
                rtt = list(waiting["rtt"])
        finally:
            for sub in subs:
                sub.undeclare()
            pong.stdin.close()
            pong.wait(5)
            stop(hio)
            out = hio.stdout.read()
            stop(emu)
    m = re.search(r"final stats: cycles (\d+), published (\d+), dxl_failures (\d+), teensy_failures (\d+)", out)
    dts = np.diff(window)
    run_s = window[-1] - window[0]
    res = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()} ({os.cpu_count()} cpus), "
                   f"load {os.getloadavg()[0]:.2f}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "seconds": round(run_s, 1),
        "state_rate_hz": round(len(dts) / run_s, 1),
        "period_median_ms": round(float(np.median(dts)) * 1e3, 3),
        "period_p99_ms": round(pct(dts, 0.99) * 1e3, 3),
        "period_error_p99_ms": round(pct(np.abs(dts - nominal), 0.99) * 1e3, 3),
        "nominal_period_ms": round(nominal * 1e3, 3),
        "command_state_rtt_median_ms": round(statistics.median(rtt) * 1e3, 3) if rtt else None,
        "command_state_rtt_p99_ms": round(pct(rtt, 0.99) * 1e3, 3) if rtt else None,
        "commands_seen": len(rtt),
        "zenoh_ping_pong_median_ms": round(statistics.median(pongs) * 1e3, 3),
        "zenoh_ping_pong_p99_ms": round(pct(pongs, 0.99) * 1e3, 3),
    }
    if m:
        cycles, published, dxl_f, teensy_f = map(int, m.groups())
        res.update(cycles=cycles, published=published, dxl_failures=dxl_f, teensy_failures=teensy_f)
    if res["command_state_rtt_median_ms"]:
        res["rtt_over_ping_pong"] = round(res["command_state_rtt_median_ms"] / res["zenoh_ping_pong_median_ms"], 2)
    print(json.dumps(res, indent=2))
    RESULTS.parent.mkdir(exist_ok=True)
    old = json.loads(RESULTS.read_text()) if RESULTS.exists() else []
    RESULTS.write_text(json.dumps(old + [res], indent=2) + "\n")
    return 0


def tp_index(joint_index: int) -> int:
    from rg_common import teensy_protocol as tp
    return tp.CHANNEL_NAMES.index(hand.JOINT_NAMES[joint_index])


if __name__ == "__main__":
    raise SystemExit(main())
