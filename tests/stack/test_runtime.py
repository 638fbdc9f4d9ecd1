"""Service runtime through real Zenoh sessions: decoding, queries, liveliness, shutdown."""

from __future__ import annotations

import pytest
import json
import subprocess
import sys
import time

import msgpack
import zenoh

from rg_common import codec, keys
from rg_common import messages as m
from rg_common.latest import Latest
from rg_common.runtime import ServiceNode
from rg_common.zconfig import make_config
from tests.zenoh_helpers import CLIENTS, Liveliness, client, free_port, python_module, spawn, stop, wait_for, endpoint

PLAIN = str(CLIENTS / "plain_client.py")


@pytest.mark.slow
def test_plain_client_payloads_decode_and_malformed_never_crash_subscribers(zenoh_router):
    ep = zenoh_router
    node = ServiceNode("decoder", "t", make_config(connect=[ep]))
    with node:
        got: dict[str, list] = {cls.KIND: [] for cls in m.ALL_MESSAGES}
        for cls in m.ALL_MESSAGES:
            node.subscribe(f"rg/t/test/{cls.KIND}", cls, lambda msg, _k, kind=cls.KIND: got[kind].append(msg))
        out = subprocess.run([sys.executable, PLAIN, ep, "publish-all", "rg/t/test"], capture_output=True, text=True, timeout=30)
        assert out.returncode == 0, out.stderr
        assert wait_for(lambda: all(len(v) >= 1 for v in got.values()), 5.0), {k: len(v) for k, v in got.items() if not v}
        time.sleep(0.2)
        all_default = {c.KIND for c in m.ALL_MESSAGES if len(c.__struct_defaults__) == len(c.__struct_fields__)}
        assert all(len(v) == 1 for k, v in got.items() if k not in all_default), {k: len(v) for k, v in got.items()}
        # a message whose every field has a default accepts any map (extra keys are allowed):
        # only the others must reject all seven malformed payloads
        all_default = [c for c in m.ALL_MESSAGES if len(c.__struct_defaults__) == len(c.__struct_fields__)]
        assert node.decode_errors >= 7 * (len(m.ALL_MESSAGES) - len(all_default))
        assert got["ResetRequest"][0].object == "mug"
        assert got["JointCommand"][0].names == ("A_pivot",)
        # the subscriber still works after the garbage
        with client(ep) as s:
            time.sleep(0.2)
            s.put("rg/t/test/LogEvent", codec.encode(m.LogEvent(2.0, "info", "still here")))
            assert wait_for(lambda: len(got["LogEvent"]) == 2, 3.0)


def test_queryable_answers_msgpack_and_json_and_rejects_bad_requests_without_dying(zenoh_router):
    def handler(req: m.ResetRequest) -> m.ResetReply:
        if req.seed == 13:
            raise RuntimeError("unlucky")
        return m.ResetReply(True, req.pose)

    pose = {"pos_m": [0.0, 0.0, 0.001], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
    ep = zenoh_router
    with ServiceNode("answerer", "t", make_config(connect=[ep])) as node:
        node.serve("rg/t/srv/x", m.ResetRequest, handler)
        with client(ep) as s:
            time.sleep(0.3)

            def ask(payload: bytes, sel="rg/t/srv/x", **kw):
                replies = list(s.get(sel, payload=payload, timeout=5.0, **kw))
                assert len(replies) == 1
                r = replies[0]
                return (True, r.ok.payload.to_bytes()) if r.ok is not None else (False, r.err.payload.to_bytes())

            ok, data = ask(msgpack.packb({"object": "cube", "pose": pose}))
            assert ok and msgpack.unpackb(data)["ok"] is True
            ok, data = ask(json.dumps({"object": "cube", "pose": pose}).encode())
            assert ok and json.loads(data)["pose"]["pos_m"] == [0.0, 0.0, 0.001]  # JSON in, JSON out
            ok, data = ask(msgpack.packb({"object": "cube", "pose": pose}), sel="rg/t/srv/x?fmt=json")
            assert ok and json.loads(data)["ok"] is True
            bad_pose = {"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}
            ok, data = ask(msgpack.packb({"object": "cube", "pose": bad_pose}))
            assert not ok and msgpack.unpackb(data)["error"] == "bad_quaternion"
            ok, data = ask(b"\x00\xff garbage")
            assert not ok and msgpack.unpackb(data)["error"] == "malformed"
            ok, data = ask(msgpack.packb({"object": "cube", "pose": pose, "seed": 13}))
            assert not ok and msgpack.unpackb(data)["error"] == "internal_error"
            ok, data = ask(msgpack.packb({"object": "cube", "pose": pose}))
            assert ok  # still serving


def test_latest_reports_age_with_an_injected_clock():
    now = [10.0]
    latest: Latest[int] = Latest(clock=lambda: now[0])
    assert latest.get() is None and latest.age_s() == float("inf")
    latest.put(1)
    now[0] = 10.25
    assert latest.get() == (1, 0.25)
    assert latest.fresh(0.3) == 1
    assert latest.fresh(0.2) is None


@pytest.mark.slow
def test_service_processes_tokens_appear_and_vanish_within_2s_of_sigterm():
    port = free_port()
    ep = endpoint(port)
    rtr = spawn(python_module("rg_stack.router", "--listen", ep))
    procs = []
    try:
        assert wait_for(lambda: _can_connect(ep), 10.0), "router did not come up"
        with client(ep) as s:
            live = Liveliness(s, "rg/**/alive/*")
            try:
                procs = [spawn(python_module("rg_tracker", "--connect", ep)),
                         spawn(python_module("rg_recorder", "--connect", ep, "--out", "/dev/null"))]
                want = {keys.alive("tracker"), keys.alive("recorder")}
                assert wait_for(lambda: want <= set(live.present), 20.0), (live.present, [p.poll() for p in procs])
                t0 = time.monotonic()
                for p in procs:
                    stop(p)
                assert all(p.returncode == 0 for p in procs), [p.stdout.read() for p in procs]
                assert wait_for(lambda: want <= set(live.gone), 2.0)
                assert max(live.gone[k] for k in want) - t0 < 2.0
            finally:
                live.close()
    finally:
        for p in procs:
            stop(p)
        stop(rtr)


@pytest.mark.slow
def test_client_in_another_process_receives_what_services_publish(zenoh_router):
    ep = zenoh_router
    trk = spawn(python_module("rg_tracker", "--connect", ep))
    try:
        with client(ep) as s:
            live = Liveliness(s, keys.alive("tracker"))
            try:
                assert wait_for(lambda: live.present, 20.0)
            finally:
                live.close()
            listener = spawn([sys.executable, PLAIN, ep, "listen", keys.state_object_pose(), "5", "15"])
            time.sleep(1.0)
            pose = m.pose_from_wire({"pos_m": [0, 0, 0], "quat_wxyz": [1, 0, 0, 0]})
            for i in range(50):
                s.put(keys.state_object_pose_truth(), codec.encode(m.ObjectPose(1.0 + i, pose, "test")))
                time.sleep(0.02)
            out, _ = listener.communicate(timeout=20)
            assert out.strip().splitlines()[-1] == "5", out
    finally:
        stop(trk)


def _can_connect(ep: str) -> bool:
    try:
        zenoh.open(make_config(connect=[ep])).close()
        return True
    except zenoh.ZError:
        return False

