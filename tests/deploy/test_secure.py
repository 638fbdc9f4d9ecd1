"""``rg certs`` + ``rg up --secure``: mutual TLS and the router's ACL by certificate common name,
checked with real sessions against a real secured stack (router, sim, controller, planner).

Acceptance of the deployment issue: a session without a certificate cannot connect; a viewer's
(and a tracker's) 100 puts on cmd/joints move nothing (judged on the sim's reported targets
and the true object pose); a client certificate can plan and manipulate; a spoofed
state/object_pose from a non-tracker certificate changes nothing.
"""

from __future__ import annotations

import datetime
import json
import subprocess
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh
from cryptography import x509

from rg_common import codec, keys
from rg_common.geometry import Pose, pose_errors, quat_from_rotvec
from rg_common.hand import JOINT_INDEX
from rg_common.messages import (ManipulateReply, ManipulateRequest, ObjectPose, PlanReply, PlanRequest, ResetReply,
                                ResetRequest, RollerState)
from rg_common.zconfig import make_config
from rg_stack import secure
from rg_stack.clients import ServiceError, call
from tests.zenoh_helpers import ALL_ALIVE, free_port, python_module, spawn, stop, read_until

pytestmark = pytest.mark.slow


def test_certs_have_the_roles_as_common_names_and_the_router_is_valid_for_localhost(tmp_path):
    written = secure.make_certs(tmp_path)
    assert {p.name for p in written} >= {"ca.pem", *(f"{r}.pem" for r in secure.ROLES), *(f"{r}.key" for r in secure.ROLES)}
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    for role in secure.ROLES:
        cert = x509.load_pem_x509_certificate((tmp_path / f"{role}.pem").read_bytes())
        assert cert.version == x509.Version.v3  # zenoh's TLS refuses v1 certificates
        assert cert.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value == role
        assert cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
        assert (tmp_path / f"{role}.key").stat().st_mode & 0o077 == 0
    router = x509.load_pem_x509_certificate((tmp_path / "router.pem").read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["localhost"]
    assert [str(i) for i in san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    assert router.not_valid_after_utc - datetime.datetime.now(datetime.timezone.utc) > datetime.timedelta(days=300)
    with pytest.raises(FileExistsError):  # a second CA over the first would orphan every certificate
        secure.make_certs(tmp_path)


def test_rg_up_secure_refuses_a_missing_cert_dir_and_a_plain_endpoint(tmp_path):
    out = subprocess.run(python_module("rg_stack", "up", "--secure", str(tmp_path / "nope")), capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and "rg certs --out" in out.stderr
    secure.make_certs(tmp_path)
    out = subprocess.run(python_module("rg_stack", "up", "--secure", str(tmp_path), "--listen", "tcp/127.0.0.1:17999"),
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and "TLS only" in out.stderr


def _cfg(certs: Path, role: str, ep: str) -> zenoh.Config:
    return make_config(connect=[ep], extra=secure.tls_client_entries(certs, role))


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    certs = tmp_path_factory.mktemp("certs")
    secure.make_certs(certs)
    port = free_port()
    ep = f"tls/localhost:{port}"
    up = spawn(python_module("rg_stack", "up", "--secure", str(certs), "--listen", ep, "--log-level", "WARNING"))
    try:
        lines = read_until(up, ALL_ALIVE, 90)
        assert any(ALL_ALIVE in ln for ln in lines), "".join(lines)
        with zenoh.open(_cfg(certs, "client", ep)) as s:
            rep = call(s, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity()), ResetReply, 60.0)
            assert rep.ok
            yield certs, ep, port, s
    finally:
        stop(up, timeout_s=10.0)


def test_a_session_without_a_certificate_cannot_connect(secured):
    certs, ep, port, _ = secured
    for cfg in (make_config(connect=[f"tcp/127.0.0.1:{port}"]),  # plain TCP on the TLS port
                make_config(connect=[ep], extra=[f'transport/link/tls/root_ca_certificate:{json.dumps(str(certs / "ca.pem"))}'])):
        cfg.insert_json5("connect/timeout_ms", json.dumps({"client": 1500}))
        with pytest.raises(zenoh.ZError):
            zenoh.open(cfg).close()


def _targets(s: zenoh.Session) -> np.ndarray:
    got: list[RollerState] = []
    sub = s.declare_subscriber(keys.state_rollers(), lambda smp: got.append(codec.decode(RollerState, smp.payload.to_bytes())))
    try:
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        sub.undeclare()
    assert got, "no state/rollers reaches the client"
    return np.asarray(got[-1].target)


@pytest.mark.parametrize("role", ["viewer", "tracker"])
def test_puts_on_cmd_joints_from_a_role_without_the_right_move_nothing(secured, role):
    certs, ep, _, client = secured
    before = _targets(client)
    truth_before = _truth(client)
    assert abs(before[JOINT_INDEX["A_base"]] - 0.2) > 0.05  # the spoof below would be visible
    with zenoh.open(_cfg(certs, role, ep)) as s:
        for _ in range(100):
            s.put(keys.cmd_joints(), msgpack.packb({"stamp_s": time.time(), "names": ["A_base"], "position": [0.2]}))
            time.sleep(0.002)
        time.sleep(0.3)
    after = _targets(client)
    np.testing.assert_allclose(after, before, atol=1e-6)
    moved = pose_errors(truth_before, _truth(client))
    assert moved[0] < 5e-4 and moved[1] < 1e-3, moved  # the held cube did not move either (on truth)


def test_a_client_certificate_can_plan_and_manipulate(secured):
    _, _, _, s = secured
    goal = Pose((0.0, 0.0, 0.0), tuple(quat_from_rotvec(np.radians([0.0, 0.0, 30.0]))))
    plan = call(s, keys.srv_plan(), PlanRequest(start=Pose.identity(), goal=goal, object="cube"), PlanReply, 30.0)
    assert plan.found and len(plan.waypoints) >= 2
    rep = call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=True, timeout_s=40.0), ManipulateReply, 60.0)
    assert rep.success, rep
    truth = _truth(s)
    e_p, e_q = pose_errors(goal, truth)
    assert e_p < 0.005 and e_q < 0.05, (e_p, e_q)


def _truth(s: zenoh.Session) -> Pose:
    got: list[ObjectPose] = []
    sub = s.declare_subscriber(keys.state_object_pose_truth(), lambda smp: got.append(codec.decode(ObjectPose, smp.payload.to_bytes())))
    try:
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        sub.undeclare()
    assert got
    return got[-1].pose


def test_a_spoofed_object_pose_from_a_non_tracker_certificate_changes_nothing(secured):
    certs, ep, _, s = secured
    call(s, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity()), ResetReply, 60.0)
    goal = Pose((0.0, 0.0, 0.0), tuple(quat_from_rotvec(np.radians([0.0, 0.0, 90.0]))))
    spoof = codec.encode(ObjectPose(time.time(), goal, "tracker"))
    with zenoh.open(_cfg(certs, "client", ep)) as stranger:
        pub = stranger.declare_publisher(keys.state_object_pose())
        stop_at = time.monotonic() + 2.5

        # the controller would answer "reached" at once if it believed the spoof
        def spam() -> None:
            while time.monotonic() < stop_at:
                pub.put(spoof)
                time.sleep(0.002)

        t = threading.Thread(target=spam)
        t.start()
        try:
            rep = call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=False, timeout_s=1.0), ManipulateReply, 20.0)
        finally:
            t.join()
            pub.undeclare()
    assert not rep.success, rep
    truth = _truth(s)
    assert pose_errors(rep.final, truth)[0] < 0.003  # the reply reports the measured pose, not the spoof
