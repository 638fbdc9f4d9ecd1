"""Host-side checks of deploy/test-compose.sh: a plain Zenoh client on the host's loopback.

    python deploy/compose_client.py ENDPOINT alive NAME[,NAME...] [--timeout S]
    python deploy/compose_client.py ENDPOINT gone NAME [--timeout S]
    python deploy/compose_client.py ENDPOINT plan
    python deploy/compose_client.py ENDPOINT manipulate [--deg 30] [--planner]
    python deploy/compose_client.py ENDPOINT refused          (secure profile: a session without a certificate)
  --config FILE: a Zenoh client config (e.g. the client.json5 of `rg certs`), ENDPOINT still applies

``manipulate`` resets the cube in the sim, asks srv/manipulate for a rotation about z and
judges the outcome on the sim's ground truth (``state/sim/object_pose_truth``), not on the
controller's reply: exit 0 only when the true pose is within 5 mm / 0.05 (eq. 5) of the goal.
Each command prints one line and exits non-zero on failure.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import zenoh

from rg_common import codec, keys
from rg_common.geometry import Pose, pose_errors, quat_from_rotvec
from rg_common.messages import ManipulateReply, ManipulateRequest, ObjectPose, PlanReply, PlanRequest, ResetReply, ResetRequest
from rg_common.zconfig import make_config
from rg_stack.clients import ServiceError, call

POS_TOL_M = 0.005
ORI_TOL = 0.05


def _tokens(s: zenoh.Session) -> set[str]:
    return {keys.service_of_alive_key(str(r.ok.key_expr)) for r in s.liveliness().get(keys.alive_all(), timeout=2.0) if r.ok}


def _truth(s: zenoh.Session) -> Pose:
    got: list[bytes] = []
    sub = s.declare_subscriber(keys.state_object_pose_truth(), lambda smp: got.append(smp.payload.to_bytes()))
    try:
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        sub.undeclare()
    if not got:
        raise SystemExit("no ground truth on state/sim/object_pose_truth")
    return codec.decode(ObjectPose, got[-1]).pose


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("endpoint")
    p.add_argument("what", choices=("alive", "gone", "plan", "manipulate", "refused"))
    p.add_argument("names", nargs="?", default="")
    p.add_argument("--timeout", type=float, default=120.0)
    p.add_argument("--deg", type=float, default=30.0)
    p.add_argument("--planner", action="store_true")
    p.add_argument("--config", default=None, metavar="FILE")
    a = p.parse_args(argv)
    t0 = time.monotonic()
    if a.what == "refused":
        cfg = make_config(connect=[a.endpoint])
        cfg.insert_json5("connect/timeout_ms", '{"client": 2000}')
        try:
            zenoh.open(cfg).close()
        except zenoh.ZError as e:
            print(f"refused: a session without a certificate cannot connect to {a.endpoint} ({str(e).splitlines()[0][:80]})")
            return 0
        print(f"refused: FAIL, a session without a certificate connected to {a.endpoint}", file=sys.stderr)
        return 1
    with zenoh.open(make_config(connect=[a.endpoint], config_file=a.config)) as s:
        if a.what in ("alive", "gone"):
            want = {n for n in a.names.split(",") if n}
            while time.monotonic() - t0 < a.timeout:
                have = _tokens(s)
                if (want <= have) if a.what == "alive" else not (want & have):
                    print(f"{a.what}: {', '.join(sorted(want))} after {time.monotonic() - t0:.1f} s (tokens: {', '.join(sorted(have))})")
                    return 0
                time.sleep(0.5)
            print(f"{a.what}: timed out after {a.timeout:.0f} s; tokens: {', '.join(sorted(_tokens(s)))}", file=sys.stderr)
            return 1
        goal = Pose((0.0, 0.0, 0.0), tuple(quat_from_rotvec(np.radians([0.0, 0.0, a.deg]))))
        try:
            if a.what == "plan":
                r = call(s, keys.srv_plan(), PlanRequest(start=Pose.identity(), goal=goal, object="cube"), PlanReply, 60.0)
                print(f"plan: found={r.found}, {len(r.waypoints)} waypoints, {r.iterations} iterations, {r.planning_time_s:.2f} s")
                return 0 if r.found else 1
            reset = call(s, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity()), ResetReply, 60.0)
            if not reset.ok:
                print("manipulate: the reset failed", file=sys.stderr)
                return 1
            rep = call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=a.planner, timeout_s=60.0),
                       ManipulateReply, 90.0)
        except ServiceError as e:
            print(f"{a.what}: {e}", file=sys.stderr)
            return 1
        time.sleep(0.2)
        e_p, e_q = pose_errors(goal, _truth(s))
        ok = rep.success and e_p < POS_TOL_M and e_q < ORI_TOL
        print(f"manipulate: reply success={rep.success} ({rep.reason}, {rep.steps} steps); on truth: "
              f"{1e3 * e_p:.2f} mm, orientation error {e_q:.4f} -> {'PASS' if ok else 'FAIL'}")
        return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
