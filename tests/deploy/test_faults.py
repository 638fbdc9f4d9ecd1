"""Faults the stack survives, on a real stack: a rg-router, the sim, the controller and the
planner as separate processes sharing a stack key (as ``rg up`` runs them), and host clients.

* cancel (srv/manipulate/cancel) ends a manipulation within a control period and the hand holds;
* the e-stop (cmd/stop) ends it, the sim drops joint commands, new motion is refused until resume;
* a pose from a session without the stack key is ignored (the issue's fake success);
* SIGKILL of one service during a manipulation: no joint command after it, the others keep
  running, the service restarted alone serves the next request;
* a router restart: every service is back (tokens, a served request) within 5 s, none restarted.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
import zenoh

from rg_common import codec, keys, trust
from rg_common.geometry import Pose, pose_errors, quat_from_rotvec
from rg_common.hand import JOINT_INDEX
from rg_common.messages import (CancelReply, CancelRequest, JointCommand, ManipulateReply, ManipulateRequest, ObjectPose,
                                ResetReply, ResetRequest, RollerState, StopCommand)
from rg_common.zconfig import make_config
from benchmarks import fuzz
from rg_stack.clients import ServiceError, call
from tests.zenoh_helpers import Liveliness, endpoint, free_port, python_module, spawn, stop, wait_for

pytestmark = pytest.mark.slow

RATE = "2.0"
SERVICES = {"sim": ("rg_sim", "--rate-factor", RATE), "controller": ("rg_controller",), "planner": ("rg_planner",)}
RECONNECT_BOUND_S = 5.0


def _goal(deg: float) -> Pose:
    return Pose((0.0, 0.0, 0.0), tuple(quat_from_rotvec(np.radians([0.0, 0.0, deg]))))


class Stack:
    def __init__(self) -> None:
        self.port = free_port()
        self.ep = endpoint(self.port)
        self.env = dict(os.environ, **{trust.ENV_KEY: trust.new_key().hex()})
        self.procs: dict = {}
        self.start_router()
        for name in SERVICES:
            self.start(name)

    def start_router(self) -> None:
        self.procs["router"] = spawn(python_module("rg_stack.router", "--listen", self.ep, "--log-level", "WARNING"))

    def start(self, name: str) -> None:
        mod, *extra = SERVICES[name]
        self.procs[name] = spawn(python_module(mod, "--connect", self.ep, "--log-level", "WARNING", *extra), env=self.env)

    def kill(self, name: str) -> float:
        os.killpg(self.procs[name].pid, signal.SIGKILL)
        t = time.monotonic()
        self.procs[name].wait()
        return t

    def running(self) -> dict[str, bool]:
        return {n: p.poll() is None for n, p in self.procs.items()}

    def close(self) -> None:
        for n, p in self.procs.items():
            if n != "router":
                stop(p)
        stop(self.procs["router"])


@pytest.fixture(scope="module")
def stack():
    st = Stack()
    try:
        with zenoh.open(make_config(connect=[st.ep])) as s:
            st.session = s
            st.live = Liveliness(s, keys.alive_all())
            st.commands: list[tuple[float, JointCommand]] = []
            st.states: list[RollerState] = []
            sub = s.declare_subscriber(keys.cmd_joints(), lambda smp: st.commands.append(
                (time.monotonic(), codec.decode(JointCommand, smp.payload.to_bytes()))))
            sub2 = s.declare_subscriber(keys.state_rollers(), lambda smp: st.states.append(
                codec.decode(RollerState, smp.payload.to_bytes())))
            try:
                assert wait_for(lambda: all(keys.alive(n) in st.live.present for n in SERVICES), 60.0), st.running()
                yield st
            finally:
                sub.undeclare()
                sub2.undeclare()
                st.live.close()
    finally:
        st.close()


def _alive(st, names=SERVICES) -> bool:
    return all(keys.alive(n) in st.live.present for n in names)


def _reset(st) -> None:
    assert call(st.session, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity()), ResetReply, 60.0).ok


def _manipulate_async(st, req: ManipulateRequest) -> tuple[threading.Thread, list]:
    box: list = []

    def run() -> None:
        try:
            box.append(call(st.session, keys.srv_manipulate(), req, ManipulateReply, req.timeout_s + 20.0))
        except ServiceError as e:
            box.append(e)

    t = threading.Thread(target=run)
    t.start()
    return t, box


def _wait_commands(st, after: float, n: int = 5) -> None:
    assert wait_for(lambda: sum(1 for t, _ in st.commands if t > after) >= n, 10.0), "the controller sends no command"


def test_cancel_ends_the_manipulation_within_a_control_period_and_the_hand_holds(stack):
    st = stack
    _reset(st)
    t0 = time.monotonic()
    t, box = _manipulate_async(st, ManipulateRequest("cube", _goal(90.0), use_planner=False, timeout_s=30.0))
    _wait_commands(st, t0)
    t_cancel = time.monotonic()
    rep = call(st.session, keys.srv_manipulate_cancel(), CancelRequest("test"), CancelReply, 5.0)
    t_replied = time.monotonic()
    t.join(30)
    assert rep.cancelled, rep
    assert isinstance(box[0], ManipulateReply) and not box[0].success and box[0].reason == "cancelled", box
    after_reply = [c for tc, c in st.commands if tc > t_replied]
    assert not after_reply, f"{len(after_reply)} joint commands after the cancel was acknowledged"
    last_cmd = max(tc for tc, _ in st.commands)
    # one control period is 10 ms; the bound allows for delivery on a loaded 2-core box
    assert last_cmd - t_cancel < 0.05, f"last command {1e3 * (last_cmd - t_cancel):.1f} ms after the cancel"
    time.sleep(0.1)  # a state sampled before the last command reached the sim may still be in flight
    n = len(st.states)
    time.sleep(0.5)
    held = [s.target for s in st.states[n:]]
    assert held and all(np.allclose(h, held[0]) for h in held), "the hand's targets moved after the cancel"
    # nothing running: a second cancel says so and changes nothing
    again = call(st.session, keys.srv_manipulate_cancel(), CancelRequest(), CancelReply, 5.0)
    assert not again.cancelled


def _stop(st, action: str) -> None:
    st.session.put(keys.cmd_stop(), codec.encode(StopCommand(time.time(), action, "test")), encoding=codec.MSGPACK_ENCODING)


def test_estop_ends_the_manipulation_and_refuses_motion_until_resume(stack):
    st = stack
    _reset(st)
    t0 = time.monotonic()
    t, box = _manipulate_async(st, ManipulateRequest("cube", _goal(90.0), use_planner=False, timeout_s=30.0))
    _wait_commands(st, t0)
    _stop(st, "stop")
    t.join(30)
    try:
        assert isinstance(box[0], ManipulateReply) and box[0].reason == "estop", box
        with pytest.raises(ServiceError) as e:
            call(st.session, keys.srv_manipulate(), ManipulateRequest("cube", _goal(10.0), use_planner=False), ManipulateReply, 10.0)
        assert e.value.error == "estopped"
        # the sim honours the e-stop: a direct joint command is dropped
        time.sleep(0.1)
        before = np.asarray(st.states[-1].target)
        for _ in range(20):
            st.session.put(keys.cmd_joints(), codec.encode(JointCommand(time.time(), ("A_base",), (before[JOINT_INDEX["A_base"]] + 0.1,))))
            time.sleep(0.005)
        time.sleep(0.2)
        np.testing.assert_allclose(st.states[-1].target, before, atol=1e-6)
        with pytest.raises(ServiceError) as e:
            call(st.session, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity()), ResetReply, 10.0)
        assert e.value.error == "estopped"
    except BaseException:
        _stop(st, "resume")
        raise
    # lifted with the CLI: `rg stop --resume` (its puts must reach the sim and the controller)
    out = subprocess.run(python_module("rg_stack", "stop", "--resume", "--connect", st.ep), capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "resume published" in out.stdout, out.stdout + out.stderr
    time.sleep(0.2)
    _reset(st)
    rep = call(st.session, keys.srv_manipulate(), ManipulateRequest("cube", _goal(20.0), use_planner=False, timeout_s=30.0),
               ManipulateReply, 50.0)
    assert rep.success, rep


def _truth(st) -> Pose:
    got: list = []
    sub = st.session.declare_subscriber(keys.state_object_pose_truth(), lambda smp: got.append(smp.payload.to_bytes()))
    try:
        assert wait_for(lambda: bool(got), 5.0)
    finally:
        sub.undeclare()
    return codec.decode(ObjectPose, got[-1]).pose


def test_a_pose_from_a_session_without_the_stack_key_is_ignored(stack):
    st = stack
    _reset(st)
    goal = _goal(90.0)
    spoof = codec.encode(ObjectPose(time.time() + 1e6, goal, "tracker"))  # even a 'newer' stamp
    stop_at = time.monotonic() + 2.0

    def spam() -> None:
        with zenoh.open(make_config(connect=[st.ep])) as stranger:
            pub = stranger.declare_publisher(keys.state_object_pose())
            while time.monotonic() < stop_at:
                pub.put(spoof, attachment=b"rg1:tracker:" + b"0" * 64)  # a forged tag, too
                time.sleep(0.002)
            pub.undeclare()

    th = threading.Thread(target=spam)
    th.start()
    time.sleep(0.3)
    try:
        rep = call(st.session, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=False, timeout_s=0.8),
                   ManipulateReply, 20.0)
    finally:
        th.join()
    assert not rep.success, rep  # the fake pose would read "reached, 0.0 mm" at once
    assert pose_errors(rep.final, _truth(st))[0] < 0.003


KILL_DRAIN_S = 0.3
"""Joint commands may still land this long after a service is killed (already computed or in flight)."""


@pytest.mark.parametrize("victim", ["sim", "controller", "planner"])
def test_sigkill_of_one_service_during_a_manipulation(stack, victim):
    st = stack
    assert _alive(st)
    _reset(st)
    t0 = time.monotonic()
    if victim == "planner":
        # a planner answers a direct edge in ~20 ms, faster than a test can aim a kill; so it is
        # frozen first (a hung planner), the plan request reaches it, and then it is killed
        os.killpg(st.procs["planner"].pid, signal.SIGSTOP)
    t, box = _manipulate_async(st, ManipulateRequest("cube", _goal(90.0 if victim != "planner" else 60.0),
                                                     use_planner=(victim == "planner"), timeout_s=30.0))
    if victim == "planner":
        time.sleep(0.5)  # the plan request waits at the frozen planner
        assert not box, box
    else:
        _wait_commands(st, t0)
    t_kill = st.kill(victim)
    try:
        if victim != "controller":
            t.join(40)
        # no joint command after the kill: the ones already computed or on the wire land within
        # KILL_DRAIN_S (on a loaded 2-core CI machine a few landed 30-60 ms late); a controller
        # that went on commanding without the sim's state would send ~100 per second
        late = [tc for tc, _ in st.commands if tc > t_kill + KILL_DRAIN_S]
        if victim == "planner":
            # the manipulation was still waiting for its plan: it must end without moving
            assert box and (isinstance(box[0], ServiceError) or not box[0].success), box
        assert not late, f"{len(late)} joint commands after {victim} was killed"
        others = {n: r for n, r in st.running().items() if n != victim}
        assert all(others.values()), others
        assert wait_for(lambda: keys.alive(victim) not in st.live.present, 5.0)
    finally:
        st.start(victim)  # a failed check must not leave the module's stack without the victim
    assert wait_for(lambda: _alive(st), 60.0), st.running()
    t.join(40)
    _reset(st)
    rep = call(st.session, keys.srv_manipulate(), ManipulateRequest("cube", _goal(20.0), use_planner=(victim == "planner"), timeout_s=40.0),
               ManipulateReply, 60.0)
    assert rep.success, rep


def test_every_service_reconnects_within_5_s_after_a_router_restart(stack):
    st = stack
    pids = {n: st.procs[n].pid for n in SERVICES}
    st.kill("router")
    assert wait_for(lambda: not any(keys.alive(n) in st.live.present for n in SERVICES), 5.0)
    t_restart = time.monotonic()
    st.start_router()
    assert wait_for(lambda: _alive(st), 3 * RECONNECT_BOUND_S), st.running()
    back_s = time.monotonic() - t_restart
    assert back_s < RECONNECT_BOUND_S, f"services back {back_s:.2f} s after the router restart"
    assert {n: st.procs[n].pid for n in SERVICES} == pids and all(st.running().values())
    _reset(st)
    rep = call(st.session, keys.srv_manipulate(), ManipulateRequest("cube", _goal(20.0), use_planner=True, timeout_s=40.0),
               ManipulateReply, 60.0)
    assert rep.success, rep
    print(f"tokens back {back_s:.2f} s after the router restart")


FUZZ_PER_KEY = 200
"""The suite's share of benchmarks/fuzz.py (10 000 per key there, result in benchmarks/results/fuzz.json)."""


def test_fuzzed_payloads_crash_nothing_and_every_query_is_answered(stack):
    st = stack
    try:
        sent = fuzz.fuzz_puts(st.session, FUZZ_PER_KEY, rate_hz=4000.0, seed=7)
        queries = fuzz.fuzz_queries(st.session, FUZZ_PER_KEY, in_flight=16, timeout_s=20.0, seed=7)
    finally:
        _stop(st, "resume")
    assert all(n == FUZZ_PER_KEY for n in sent.values()), sent
    assert all(q["sent"] == FUZZ_PER_KEY and q["unanswered"] == 0 for q in queries.values()), queries
    assert all(q["err"] > FUZZ_PER_KEY // 2 for q in queries.values()), queries  # the fuzz really is malformed mostly
    assert all(st.running().values()), st.running()
    assert wait_for(lambda: _alive(st), 5.0)
    time.sleep(0.3)
    _reset(st)
    rep = call(st.session, keys.srv_manipulate(), ManipulateRequest("cube", _goal(20.0), use_planner=False, timeout_s=30.0),
               ManipulateReply, 50.0)
    assert rep.success, rep
