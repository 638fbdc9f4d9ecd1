"""The planner service through real Zenoh (router, service and client sessions on loopback)."""

from __future__ import annotations

import json
import math
import threading
import time

import msgpack
import numpy as np
import pytest
from rg_common import codec, keys
from rg_common.geometry import Pose
from rg_common.hand import in_workspace
from rg_common.messages import ErrorReply, PlanEvent, PlanReply
from rg_planner.core import PlannerConfig, ThresholdScorer

from tests.planner_service._support import (
    HALF_TURN_X,
    HAND,
    IDENTITY,
    KEY,
    QUARTER_TURN_Z,
    answers,
    ask,
    cube_request,
    ellipsoid_cloud,
    planner_service,
)

THRESHOLD = PlannerConfig().threshold
SYNTHETIC = ThresholdScorer()  # the limits ScorerProvider.synthetic() uses by default


@pytest.fixture(scope="module")
def svc():
    with planner_service() as s:
        yield s


def pose_rows(wps) -> np.ndarray:
    return np.array([[*w["pos_m"], *w["quat_wxyz"]] for w in wps])


def assert_valid_path(reply: dict, start: dict, goal: dict) -> None:
    assert reply["found"] is True
    wps = reply["waypoints"]
    assert len(wps) >= 2 and len(reply["scores"]) == len(wps) - 1
    assert wps[0] == start and wps[-1] == goal, "the given start and goal, unchanged, at the ends"
    rows = pose_rows(wps)
    assert SYNTHETIC.reachable(rows[:-1], rows[1:]).all(), "every edge reachable under the synthetic scorer"
    assert all(s > THRESHOLD for s in reply["scores"])
    assert all(in_workspace(w["pos_m"]) for w in wps)
    assert reply["iterations"] >= 1 and reply["nodes"] >= 1 and reply["planning_time_s"] >= 0
    assert reply["scorer"] == "synthetic"


def test_known_object_path(svc):
    a = ask(svc.session, cube_request(seed=3))
    assert a.ok and a.encoding.startswith("application/msgpack") and not a.is_json
    assert_valid_path(a.data, IDENTITY, QUARTER_TURN_Z)
    typed = codec.decode(PlanReply, a.payload)  # a contract client's view: extra fields ignored
    assert typed.found and typed.waypoints[0] == Pose.of(IDENTITY["pos_m"], IDENTITY["quat_wxyz"])
    again = ask(svc.session, cube_request(seed=3))
    assert again.data["waypoints"] == a.data["waypoints"], "same seed, same path"


@pytest.mark.parametrize("obj", ["mug", "prism_w_handle"])
def test_other_known_objects(svc, obj):
    req = cube_request(seed=1)
    req["object"] = obj
    assert_valid_path(ask(svc.session, req).data, IDENTITY, QUARTER_TURN_Z)


def test_json_request_gets_json_reply(svc):
    # first-byte rule: no encoding declared (as zenoh-cli sends), leading blanks allowed
    a = ask(svc.session, b"  " + json.dumps(cube_request()).encode())
    assert a.ok and a.is_json and a.encoding.startswith("application/json")
    assert_valid_path(json.loads(a.payload), IDENTITY, QUARTER_TURN_Z)
    # MessagePack request, JSON asked for in the selector
    b = ask(svc.session, cube_request(), params="fmt=json")
    assert b.ok and b.is_json
    assert_valid_path(json.loads(b.payload), IDENTITY, QUARTER_TURN_Z)
    # errors follow the same rule
    bad = dict(cube_request(), object="teapot")
    e = ask(svc.session, json.dumps(bad).encode())
    assert not e.ok and e.is_json and json.loads(e.payload)["error"] == "unknown_value"
    e2 = ask(svc.session, bad, params="fmt=json")
    assert not e2.ok and e2.is_json


@pytest.mark.parametrize("n", [64, 3000, 20000])
def test_unseen_object_as_point_cloud(svc, n):
    req = {"points": ellipsoid_cloud(n, seed=n), "start": IDENTITY, "goal": QUARTER_TURN_Z, "seed": 2}
    assert_valid_path(ask(svc.session, req).data, IDENTITY, QUARTER_TURN_Z)


def _bad(**change) -> dict:
    req = cube_request(max_iterations=50, timeout_s=1.0)
    for k, v in change.items():
        if v is _DROP:
            req.pop(k, None)
        else:
            req[k] = v
    return req


_DROP = object()
POSE_OUT = {"pos_m": [0.025, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
POSE_FAR = {"pos_m": [0.0, 0.0, 2.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
# the rectangular prism turned 90 deg about z: its long sides overlap fingers B and C even
# with the hand fully open (rg_common.feasibility)
POSE_INFEASIBLE = {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]}
CLOUD = ellipsoid_cloud(200)
INVALID = [
    ("unknown object", _bad(object="teapot"), "unknown_value"),
    ("object not a string", _bad(object=7), "invalid_message"),
    ("neither object nor points", _bad(object=_DROP), "missing_field"),
    ("both object and points", _bad(points=CLOUD), "missing_field"),
    ("too few points", _bad(object=_DROP, points=CLOUD[:63]), "bad_shape"),
    ("too many points", _bad(object=_DROP, points=ellipsoid_cloud(20001)), "bad_shape"),
    ("points not triples", _bad(object=_DROP, points=[[0.0, 0.01]] * 100), "bad_shape"),
    ("non-finite point", _bad(object=_DROP, points=CLOUD[:99] + [[math.inf, 0.0, 0.0]]), "non_finite"),
    ("NaN point", _bad(object=_DROP, points=[[math.nan, 0.0, 0.0]] + CLOUD[1:]), "non_finite"),
    ("cloud in millimetres", _bad(object=_DROP, points=(np.array(CLOUD) * 1000).tolist()), "out_of_range"),
    ("cloud off its origin", _bad(object=_DROP, points=(np.array(CLOUD) + [0.0, 0.0, 0.2]).tolist()), "off_centre"),
    ("degenerate cloud", _bad(object=_DROP, points=[[0.001, 0.0, 0.0]] * 100), "bad_cloud"),
    ("NaN start position", _bad(start={"pos_m": [math.nan, 0, 0], "quat_wxyz": [1, 0, 0, 0]}), "non_finite"),
    ("infinite goal quaternion", _bad(goal={"pos_m": [0, 0, 0], "quat_wxyz": [math.inf, 0, 0, 0]}), "non_finite"),
    ("zero quaternion", _bad(start={"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}), "bad_quaternion"),
    ("unnormalised quaternion", _bad(goal={"pos_m": [0, 0, 0], "quat_wxyz": [2, 0, 0, 0]}), "bad_quaternion"),
    ("quaternion of 3", _bad(goal={"pos_m": [0, 0, 0], "quat_wxyz": [1, 0, 0]}), "bad_shape"),
    ("start outside the workspace", _bad(start=POSE_OUT), "out_of_workspace"),
    ("goal outside the workspace", _bad(goal=POSE_OUT), "out_of_workspace"),
    ("goal metres away", _bad(goal=POSE_FAR), "out_of_range"),
    ("goal the hand cannot hold", _bad(object="rectangular", goal=POSE_INFEASIBLE), "infeasible_pose"),
    ("goal missing", _bad(goal=_DROP), "missing_field"),
    ("zero iterations", _bad(max_iterations=0), "out_of_range"),
    ("absurd iterations", _bad(max_iterations=10**9), "out_of_range"),
    ("iterations not an int", _bad(max_iterations=5.5), "invalid_message"),
    ("zero timeout", _bad(timeout_s=0.0), "out_of_range"),
    ("absurd timeout", _bad(timeout_s=1e9), "out_of_range"),
    ("timeout above the service limit", _bad(timeout_s=120.0), "out_of_range"),
    ("negative seed", _bad(seed=-1), "out_of_range"),
    ("other schema version", _bad(schema=99), "bad_schema"),
]


@pytest.mark.parametrize("req,code", [(r, c) for _, r, c in INVALID], ids=[n for n, _, _ in INVALID])
def test_invalid_request_is_refused_with_its_code(svc, req, code):
    a = ask(svc.session, req)
    assert not a.ok, a.data
    err = codec.decode(ErrorReply, a.payload)
    assert err.error == code, err.detail
    assert err.detail


@pytest.mark.parametrize("payload,code", [
    (b"", "malformed"), (b"\xc1\xc1", "malformed"), (b"{not json", "malformed"),
    (msgpack.packb([1, 2, 3]), "invalid_message"), (b"{}", "missing_field"),
], ids=["empty", "bad msgpack", "bad json", "not a map", "empty map"])
def test_undecodable_payload_is_refused(svc, payload, code):
    a = ask(svc.session, payload)
    assert not a.ok and a.data["error"] == code


def test_concurrent_queries_all_answered(svc):
    n = 6
    t0 = time.monotonic()
    pending = [svc.session.get(KEY, payload=msgpack.packb(cube_request(seed=i)), timeout=30.0) for i in range(n)]
    got = [answers(p) for p in pending]
    wall = time.monotonic() - t0
    assert all(len(g) == 1 and g[0].ok for g in got), got
    for g in got:
        assert_valid_path(g[0].data, IDENTITY, QUARTER_TURN_Z)
    assert wall < 30.0


def test_concurrent_from_threads_with_errors_mixed_in(svc):
    results: dict[int, object] = {}

    def worker(i: int) -> None:
        req = cube_request(seed=i) if i % 2 == 0 else dict(cube_request(), goal=POSE_OUT)
        results[i] = ask(svc.session, req)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60.0)
    assert sorted(results) == list(range(6))
    for i, a in results.items():
        assert a.ok == (i % 2 == 0)


def test_budget_runs_out(svc):
    # a half turn with edges below 40 degrees needs several edges; one iteration per tree grows
    # only children of the root (<= 40 deg from the start, >= 140 deg from the goal): no path
    a = ask(svc.session, {"object": "cube", "start": IDENTITY, "goal": HALF_TURN_X, "max_iterations": 1})
    assert a.ok
    r = a.data
    assert r["found"] is False and r["waypoints"] == [] and r["scores"] == []
    assert r["iterations"] == PlannerConfig().restarts and r["nodes"] >= r["iterations"]
    typed = codec.decode(PlanReply, a.payload)
    assert not typed.found


def test_plan_event_published_with_a_tree(svc):
    events: list[bytes] = []
    sub = svc.session.declare_subscriber(keys.event_plan(HAND), lambda s: events.append(s.payload.to_bytes()))
    try:
        time.sleep(0.3)  # let the subscription reach the router
        found = ask(svc.session, cube_request(seed=5)).data
        assert _wait(lambda: len(events) >= 1)
        not_found = ask(svc.session, {"object": "cube", "start": IDENTITY, "goal": HALF_TURN_X, "max_iterations": 1}).data
        assert _wait(lambda: len(events) >= 2)
    finally:
        sub.undeclare()
    ev = codec.decode(PlanEvent, events[0])
    assert ev.found and [p.to_dict() for p in ev.waypoints] == found["waypoints"]
    parents = np.array(ev.tree_parent)
    pos = np.array(ev.tree_pos_m)
    assert_tree(parents)
    assert 2 <= len(parents) <= svc.app.config.trace_max_nodes
    # the goal is the last node; its chain to the root passes through the waypoints' positions
    chain = [len(parents) - 1]
    while parents[chain[-1]] != -1:
        chain.append(int(parents[chain[-1]]))
    np.testing.assert_allclose(pos[chain[::-1]], [w["pos_m"] for w in found["waypoints"]], atol=1e-12)
    ev2 = codec.decode(PlanEvent, events[1])
    assert not ev2.found and ev2.waypoints == () and not_found["found"] is False
    assert_tree(np.array(ev2.tree_parent))


def assert_tree(parents: np.ndarray) -> None:
    assert parents[0] == -1 and (parents[1:] >= 0).all()
    assert (parents[1:] < np.arange(1, len(parents))).all(), "each parent is an earlier node: acyclic, one root"


def _wait(cond, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not cond():
        time.sleep(0.02)
    return cond()
