"""``rg hand scan`` on the emulated ports, and faults injected at run time through
``srv/emulator/faults``: an overloaded servo is rebooted by hand_io's policy; an unplugged
Teensy makes hand_io withdraw its liveliness and say why, and it comes back when replugged."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from rg_common import codec, keys
from rg_common.messages import EmulatorStatus, FaultRequest

from tests.hand_io.test_service import States, emulated_hand, status
from tests.zenoh_helpers import Liveliness, client, router, wait_for

from rg_sim.emulator.hand import EmulatedHand


def test_rg_hand_scan_lists_the_servos_and_the_teensy():
    with EmulatedHand() as emu:
        out = subprocess.run([sys.executable, "-m", "rg_stack", "hand", "scan", "--dynamixel-port", emu.dxl_pty.path,
                              "--teensy-port", emu.teensy_pty.path], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count("XM430-W350") == 4
    for joint in ("A_base", "B_base", "C_base", "D_base"):
        assert f"config: {joint}" in out.stdout
    assert "protocol 1" in out.stdout and "8 channels" in out.stdout


def _faults(session, req: FaultRequest) -> EmulatorStatus:
    for r in session.get(keys.srv_emulator_faults(), payload=codec.encode(req), timeout=5.0):
        return codec.decode(EmulatorStatus, r.ok.payload.to_bytes())
    raise AssertionError("no reply")


@pytest.mark.slow
def test_overload_reboot_and_teensy_unplug(tmp_path):
    with router() as ep, client(ep) as s, emulated_hand(tmp_path, ep) as (emu, hio):
        states = States(s)
        alive = Liveliness(s, keys.alive("hand_io"))
        try:
            assert wait_for(lambda: len(states.items) > 100 and alive.present, 40.0)
            st = _faults(s, FaultRequest(overload=("B_base",)))
            assert st.hw_error[1] == 0x20
            # hand_io acts when two of its polls (every 25 cycles) agree; on a loaded 2-core machine the
            # emulator answers late and polls are dropped (a CI run missed 10 s)
            assert wait_for(lambda: any("B_base: hardware error ['overload']: rebooting" in m.text for m in states.logs), 30.0)
            assert wait_for(lambda: status(s).hw_error[1] == 0, 5.0)
            n = len(states.items)
            assert wait_for(lambda: len(states.items) > n + 50, 5.0)  # publishing again
            _faults(s, FaultRequest(teensy_unplugged=True))
            assert wait_for(lambda: not alive.present, 5.0)
            # the log line and the token's withdrawal travel on different keys: either may come first
            assert wait_for(lambda: any("hand unusable" in m.text for m in states.logs), 2.0)
            n = len(states.items)
            time.sleep(0.5)
            assert len(states.items) - n < 5  # nothing published while a device is silent
            _faults(s, FaultRequest(teensy_unplugged=False))
            assert wait_for(lambda: bool(alive.present), 10.0)
            assert wait_for(lambda: len(states.items) > n + 50, 5.0)
        finally:
            alive.close()
            states.close()


@pytest.mark.slow
def test_a_stalled_hand_io_trips_the_watchdogs_and_recovers(tmp_path):
    import os
    import signal

    import numpy as np

    from rg_common import hand
    from tests.hand_io.test_service import command

    with router() as ep, client(ep) as s, emulated_hand(tmp_path, ep) as (emu, hio):
        states = States(s)
        try:
            assert wait_for(lambda: len(states.items) > 100, 40.0)
            os.killpg(hio.pid, signal.SIGSTOP)
            time.sleep(0.6)  # well over the 80 ms Bus Watchdog and the board's 100 ms, even on a loaded machine
            st = status(s)
            os.killpg(hio.pid, signal.SIGCONT)
            assert all(t > 0 for t in st.servo_watchdog_trip_s) and st.teensy_watchdog_trip_s > 0, st
            pub = s.declare_publisher(keys.cmd_joints())
            q = np.array(states.last().target)
            j = hand.JOINT_INDEX["B_base"]
            q[j] = 0.1
            for _ in range(50):
                command(pub, q)
                time.sleep(0.01)
            assert wait_for(lambda: abs(states.last().target[j] - 0.1) < 2e-3, 3.0), states.last().target[j]
            assert any("Bus Watchdog had tripped" in m.text for m in states.logs)
        finally:
            states.close()


@pytest.mark.slow
def test_a_hardware_error_found_at_start_goes_through_the_reboot_policy(tmp_path):
    """A servo already in error when hand_io connects is rebooted under the same policy, and
    said on the event log (not only in hand_io's own log file)."""
    from tests.hand_io.test_service import EMULATED
    from tests.zenoh_helpers import python_module, spawn, stop

    dxl, teensy = str(tmp_path / "dxl"), str(tmp_path / "teensy")
    with router() as ep, client(ep) as s:
        emu = spawn(python_module("rg_sim.emulator", "--connect", ep, "--dynamixel-link", dxl, "--teensy-link", teensy))
        hio = None
        states = States(s)
        alive = Liveliness(s, keys.alive("hand_io"))
        try:
            assert wait_for(lambda: _try_faults(s, FaultRequest(overload=("C_base",))) is not None, 30.0)
            hio = spawn(python_module("rg_hand_io", "--connect", ep, "--dynamixel-port", dxl, "--teensy-port", teensy,
                                      *EMULATED))
            assert wait_for(lambda: alive.present and len(states.items) > 50, 40.0)
            assert any("C_base: hardware error ['overload']: rebooting" in m.text for m in states.logs), \
                [m.text for m in states.logs]
            assert status(s).hw_error[2] == 0
        finally:
            alive.close()
            states.close()
            if hio is not None:
                stop(hio)
            stop(emu)


def _try_faults(session, req: FaultRequest) -> EmulatorStatus | None:
    try:
        return _faults(session, req)
    except AssertionError:
        return None
