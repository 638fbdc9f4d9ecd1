"""rg-hand-io against the hand emulator, both as real processes, over real pseudo-terminals
and a real Zenoh router: the contract keys, limits, e-stop, the 100 ms hold, SIGKILL (the
servos' Bus Watchdog and the board's watchdog stop the motors), and >= 10 000 cycles with 1 %
dropped replies and 1 % CRC errors."""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import threading
import time

import numpy as np
import pytest

from rg_common import codec, hand, keys
from rg_common import hardware as hw
from rg_common.messages import EmulatorStatus, JointCommand, LogEvent, RollerState, StatusRequest, StopCommand

from tests.zenoh_helpers import client, python_module, router, spawn, stop, wait_for

EMULATED = ("--latency-timer-ms", "4", "--teensy-timeout-ms", "10", "--fault-after-s", "1.0")


@contextlib.contextmanager
def emulated_hand(tmp_path, ep: str, emulator_args=()):
    dxl, teensy = str(tmp_path / "dxl"), str(tmp_path / "teensy")
    emu = spawn(python_module("rg_sim.emulator", "--connect", ep, "--dynamixel-link", dxl, "--teensy-link", teensy,
                              *emulator_args))
    hio = spawn(python_module("rg_hand_io", "--connect", ep, "--dynamixel-port", dxl, "--teensy-port", teensy, *EMULATED))
    try:
        yield emu, hio
    finally:
        stop(hio)
        stop(emu)


class States:
    def __init__(self, session):
        self.items: list[tuple[float, RollerState]] = []
        self.logs: list[LogEvent] = []
        self.lock = threading.Lock()
        self.subs = [session.declare_subscriber(keys.state_rollers(), self._cb),
                     session.declare_subscriber(keys.event_log("hand_io"), self._log)]

    def _cb(self, s):
        m = codec.decode(RollerState, s.payload.to_bytes())
        with self.lock:
            self.items.append((time.time(), m))

    def _log(self, s):
        self.logs.append(codec.decode(LogEvent, s.payload.to_bytes()))

    def last(self) -> RollerState:
        with self.lock:
            return self.items[-1][1]

    def close(self):
        for s in self.subs:
            s.undeclare()


def status(session) -> EmulatorStatus:
    for r in session.get(keys.srv_emulator_status(), payload=codec.encode(StatusRequest()), timeout=5.0):
        if r.ok is not None:
            return codec.decode(EmulatorStatus, r.ok.payload.to_bytes())
    raise AssertionError("no emulator status")


def command(pub, q) -> None:
    pub.put(codec.encode(JointCommand.full(time.time(), q)), encoding=codec.MSGPACK_ENCODING)


def _limits_ok(st: EmulatorStatus) -> None:
    for k, j in enumerate(hw.SERVO_JOINTS):
        spec = hand.joint(j)
        tol = hw.TICK_RAD if spec.unit == "rad" else 1e-4
        assert spec.lower - tol <= st.servo_goal_min[k] and st.servo_goal_max[k] <= spec.upper + tol, j
    from rg_common import teensy_protocol as tp
    for k, n in enumerate(tp.CHANNEL_NAMES):
        spec = hand.joint(n)
        assert spec.lower - 1e-6 <= st.channel_target_min[k] and st.channel_target_max[k] <= spec.upper + 1e-6, n


@pytest.mark.slow
def test_state_commands_estop_and_sigkill(tmp_path):
    with router() as ep, client(ep) as s, emulated_hand(tmp_path, ep) as (emu, hio):
        states = States(s)
        try:
            assert wait_for(lambda: len(states.items) > 200, 40.0), hio.stdout.read() if hio.poll() is not None else ""
            t0 = len(states.items)
            time.sleep(2.0)
            with states.lock:
                window = [m.stamp_s for _, m in states.items[t0:]]
            rate = (len(window) - 1) / (window[-1] - window[0])
            assert rate >= 100.0, rate
            assert states.last().names == hand.JOINT_NAMES and states.last().target is not None
            pub = s.declare_publisher(keys.cmd_joints())
            # a command is followed (rate-limited), then held when it goes stale
            q = np.array(states.last().target)
            i = hand.JOINT_INDEX["A_roller"]
            goal = q.copy()
            goal[i] += 3.0
            for _ in range(30):
                command(pub, goal)
                time.sleep(0.01)
            assert wait_for(lambda: abs(states.last().target[i] - goal[i]) < 1e-3, 2.0)
            # e-stop: commands are refused, every motor holds
            stop_pub = s.declare_publisher(keys.cmd_stop())
            stop_pub.put(codec.encode(StopCommand(time.time(), "stop", "test")), encoding=codec.MSGPACK_ENCODING)
            time.sleep(0.2)
            held = np.array(states.last().target)
            goal2 = held.copy()
            goal2[i] += 2.0
            for _ in range(20):
                command(pub, goal2)
                time.sleep(0.01)
            assert abs(states.last().target[i] - held[i]) < 0.05
            # refusals are logged at most every 2 s; on a loaded machine the loop may apply the stop
            # after the burst above, so keep commanding until the refusal is heard
            def refused_logged():
                command(pub, goal2)
                return any("refused" in m.text for m in states.logs)

            assert wait_for(refused_logged, 10.0)
            assert abs(states.last().target[i] - held[i]) < 0.05
            stop_pub.put(codec.encode(StopCommand(time.time(), "resume")), encoding=codec.MSGPACK_ENCODING)
            time.sleep(0.1)
            for _ in range(30):
                command(pub, goal2)
                time.sleep(0.01)
            assert wait_for(lambda: abs(states.last().target[i] - goal2[i]) < 1e-3, 2.0)
            # SIGKILL mid-motion: the servos' Bus Watchdog and the board's watchdog stop the motors
            b = hand.JOINT_INDEX["A_base"]
            spin = states.last().target
            moving = np.array(spin)
            for k in range(50):
                moving[i] += 0.2
                moving[b] = 0.1 * math.sin(k / 5.0)
                command(pub, moving)
                time.sleep(0.01)
            os.killpg(hio.pid, signal.SIGKILL)
            hio.wait()
            time.sleep(0.6)
            st = status(s)
            for k, j in enumerate(hw.SERVO_JOINTS):
                trip, last = st.servo_watchdog_trip_s[k], st.servo_last_rx_s[k]
                # within 100 ms of the last packet read (on a loaded machine the emulator may read the
                # last buffered bytes after the trip: only the upper bound is the requirement)
                assert trip > 0 and trip - last <= 0.100 + 0.005, (j, trip - last)
            assert st.teensy_watchdog_trip_s > 0 and st.teensy_watchdog_trip_s - st.teensy_last_rx_s <= 0.100 + 0.005
            moved_since = np.abs(np.array(status(s).position) - np.array(st.position))
            time.sleep(0.3)
            st2 = status(s)
            assert np.abs(np.array(st2.position) - np.array(st.position))[[b, i]].max() < 0.02, moved_since
            _limits_ok(st2)
        finally:
            states.close()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_ten_thousand_cycles_with_dropped_replies_and_crc_errors(tmp_path):
    faults = ("--drop-rate", "0.01", "--crc-error-rate", "0.01", "--seed", "14")
    with router() as ep, client(ep) as s, emulated_hand(tmp_path, ep, faults) as (emu, hio):
        states = States(s)
        try:
            assert wait_for(lambda: len(states.items) > 100, 40.0)
            pub = s.declare_publisher(keys.cmd_joints())
            q0 = np.array(states.last().target)
            k = 0
            deadline = time.monotonic() + 400.0  # ~35 s alone; far longer beside the rest of the suite
            while len(states.items) < 10_200 and time.monotonic() < deadline:
                q = q0.copy()
                for f in ("A", "B", "C"):
                    q[hand.JOINT_INDEX[f"{f}_base"]] = float(np.clip(q0[hand.JOINT_INDEX[f"{f}_base"]] + 0.2 * math.sin(k / 20),
                                                                     *hand.BASE_LIMIT_RAD))
                q[hand.JOINT_INDEX["D_base"]] = 0.02 * math.sin(k / 15)  # up to the palm's limits
                q[hand.JOINT_INDEX["A_pivot"]] = math.pi * math.sin(k / 30)
                q[hand.JOINT_INDEX["B_roller"]] = q0[hand.JOINT_INDEX["B_roller"]] + 0.05 * k
                command(pub, q)
                k += 1
                time.sleep(0.01)
            assert hio.poll() is None and emu.poll() is None
            st = status(s)
            assert st.dropped > 50 and st.corrupted > 50
            _limits_ok(st)
            stop(hio)
            out = hio.stdout.read()
            m = re.search(r"final stats: cycles (\d+), published (\d+), dxl_failures (\d+), teensy_failures (\d+)", out)
            assert m, out[-2000:]
            cycles, published, dxl_f, teensy_f = map(int, m.groups())
            assert cycles >= 10_000
            # every cycle that published nothing had a failed exchange; none published stale data
            assert cycles - published <= dxl_f + teensy_f
            with states.lock:
                stamps = [m.stamp_s for _, m in states.items]
            assert all(b > a for a, b in zip(stamps, stamps[1:]))
            # the test's own subscriber may miss samples on a loaded machine; what it saw is in order
            assert len(stamps) >= 0.95 * published - 100
            print(f"\ncycles {cycles}, published {published}, dxl failures {dxl_f}, teensy failures {teensy_f}, "
                  f"emulator dropped {st.dropped}, corrupted {st.corrupted}")
        finally:
            states.close()
