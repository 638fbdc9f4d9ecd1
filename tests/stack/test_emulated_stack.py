"""The acceptance of the hardware issue, on the emulated hand: ``rg up --backend emulated``,
``rg reset``, ``rg manipulate --goal-rotvec-deg 0 0 45 --no-planner`` reaching the goal judged
on the emulator's ground truth (every motor command went through dynamixel-sdk and pyserial
bytes), then ``rg swap`` to the sim and back with a manipulation after each swap, the
controller's and planner's pids unchanged, and a swap during a motion ending it with a reason."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from rg_common import codec, keys
from rg_common.geometry import Pose, pose_errors, quat_from_rotvec
from rg_common.messages import EmulatorStatus, ObjectPose, ProgressEvent, StatusRequest, SwapReply, SwapRequest

from tests.zenoh_helpers import ALL_ALIVE, client, endpoint, free_port, python_module, read_until, spawn, stop

POS_TOL_M, ORI_TOL = 0.005, 0.05


def rg(ep: str, *args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rg_stack", *args, "--connect", ep], capture_output=True, text=True,
                          timeout=timeout)


def manipulate(ep: str, deg: float) -> dict:
    out = rg(ep, "manipulate", "--object", "cube", "--goal-rotvec-deg", "0", "0", str(deg), "--no-planner", "--json")
    return json.loads(out.stdout)


class Truth:
    def __init__(self, session):
        self.pose: Pose | None = None
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(keys.state_object_pose_truth(), self._cb)

    def _cb(self, s):
        with self.lock:
            self.pose = codec.decode(ObjectPose, s.payload.to_bytes()).pose


@pytest.mark.slow
def test_emulated_stack_manipulates_and_swaps():
    ep = endpoint(free_port())
    up = spawn(python_module("rg_stack", "up", "--backend", "emulated", "--listen", ep))
    try:
        lines = read_until(up, ALL_ALIVE, 120.0)
        assert any(ALL_ALIVE in ln for ln in lines), "".join(lines[-40:])
        pids = {n: int(p) for n, p in re.findall(r"started (\w+) \(pid (\d+)\)", "".join(lines))}
        assert {"hand_emulator", "hand_io", "controller", "planner"} <= set(pids)
        threading.Thread(target=lambda: [lines.append(ln) for ln in iter(up.stdout.readline, "")], daemon=True).start()
        with client(ep) as s:
            truth = Truth(s)
            try:
                assert "ok" in rg(ep, "reset", "--object", "cube").stdout
                goal = Pose.of(np.zeros(3), quat_from_rotvec(np.radians([0.0, 0.0, 45.0])))
                reply = manipulate(ep, 45.0)
                time.sleep(0.1)
                with truth.lock:
                    final = truth.pose
                e_p, e_q = pose_errors(goal, final)
                print(f"\nemulated 45 deg: {reply['reason']}, truth errors {e_p * 1e3:.2f} mm, {e_q:.4f}")
                assert reply["success"] and e_p < POS_TOL_M and e_q < ORI_TOL, (reply, e_p, e_q)
                st = None
                for r in s.get(keys.srv_emulator_status(), payload=codec.encode(StatusRequest()), timeout=5.0):
                    st = codec.decode(EmulatorStatus, r.ok.payload.to_bytes())
                assert st is not None and st.dynamixel_replies > 1000 and st.teensy_replies > 1000
                # the rollers and bases were driven through the byte protocols
                assert max(b - a for a, b in zip(st.channel_target_min, st.channel_target_max)) > 0.1
                assert max(b - a for a, b in zip(st.servo_goal_min, st.servo_goal_max)) > 0.0
            finally:
                truth.sub.undeclare()
        # swap to the sim and back: a manipulation after each, the controller and planner kept
        for to in ("sim", "emulated"):
            out = rg(ep, "swap", "--to", to)
            assert out.returncode == 0 and f"backend {to}" in out.stdout, out.stdout + out.stderr
            kept = {n: int(p) for n, p in re.findall(r"(\w+) \(pid (\d+)\)", out.stdout.split("kept", 1)[1])}
            assert kept["controller"] == pids["controller"] and kept["planner"] == pids["planner"]
            assert "ok" in rg(ep, "reset", "--object", "cube").stdout
            reply = manipulate(ep, 30.0)
            print(f"after swap to {to}: {reply['reason']} {reply['pos_error_m'] * 1e3:.2f} mm {reply['orientation_error']:.4f}")
            assert reply["success"], reply
        # a swap during a motion ends it with a reason, never a false "dropped"
        with client(ep) as s:
            started = threading.Event()
            sub = s.declare_subscriber(keys.event_manipulate(), lambda smp: started.set() if codec.decode(
                ProgressEvent, smp.payload.to_bytes()).phase == "start" else None)
            try:
                m = subprocess.Popen([sys.executable, "-m", "rg_stack", "manipulate", "--object", "cube", "--goal-rotvec-deg",
                                      "0", "0", "-60", "--no-planner", "--json", "--connect", ep], stdout=subprocess.PIPE, text=True)
                assert started.wait(60.0)
                time.sleep(0.3)
                replies = list(s.get(keys.srv_stack_swap(), payload=codec.encode(SwapRequest("sim")), timeout=90.0))
                assert replies and replies[0].ok is not None and codec.decode(SwapReply, replies[0].ok.payload.to_bytes()).ok
            finally:
                sub.undeclare()
        reply = json.loads(m.communicate(timeout=120)[0])
        assert not reply["success"] and reply["reason"] == "backend_changed", reply
        for name in ("controller", "planner"):
            os.kill(pids[name], 0)
        assert up.poll() is None
    finally:
        stop(up, timeout_s=15.0)


def test_emulated_and_hardware_plans():
    from rg_stack.launcher import BACKEND_PROCESSES, HardwarePorts, backend_args, plan_stack

    extra = backend_args("emulated", "/tmp/run")
    plan = plan_stack(backend="emulated", extra_args=extra, python="py")
    assert plan.names == ["router", "hand_emulator", "hand_io", "controller", "planner"]
    emu, hio = plan.processes[1].argv, plan.processes[2].argv
    assert emu[emu.index("--dynamixel-link") + 1] == hio[hio.index("--dynamixel-port") + 1] == "/tmp/run/dynamixel"
    assert emu[emu.index("--teensy-link") + 1] == hio[hio.index("--teensy-port") + 1] == "/tmp/run/teensy"
    hw_args = backend_args("hardware", "/tmp/run", HardwarePorts("/dev/ttyUSB3", "/dev/ttyACM1", "hand.toml"))
    assert hw_args == {"hand_io": ["--dynamixel-port", "/dev/ttyUSB3", "--teensy-port", "/dev/ttyACM1", "--hw-config", "hand.toml"]}
    # a swap never touches the controller or the planner
    assert all({"controller", "planner"}.isdisjoint(v) for v in BACKEND_PROCESSES.values())
