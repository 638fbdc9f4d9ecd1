"""The tags + IMU tracker: tracking error while manipulating, closed-loop success vs the truth,
and the latency from exposure to published pose.

    uv run python benchmarks/bench_tracker.py [--pairs 20] [--seed 0] [--live-s 20] [--out benchmarks/results/bench_tracker.json]

1. In process, on simulated time (``rg_lab.studies.tracking``): cube pairs drawn as ``rg eval``
   draws them (random start and goal in the workspace, orientation uniform in SO(3)), each driven
   by the controller alone (the paper's condition 3) twice: on the true pose and on the
   tracker's fused pose (rendered camera 30 Hz, 45 ms exposure-to-delivery; IMU 100 Hz, 20-28
   ms). Success on the true final pose (5 mm, 0.05). Tracking error of the fused pose vs the
   true pose at the fused pose's stamp, over every control step of every tracked episode; and
   vs the true pose at the same instant ("now", which adds the IMU's latency). One episode
   with a 1.5 s camera dropout shows the stale flag and the gyro-only orientation.
2. Live, over Zenoh (``rg up --tracking tags-imu --only sim,tracker,controller``, real time):
   while the controller manipulates the cube, the fused poses on ``state/object_pose`` vs
   ``state/sim/object_pose_truth`` at the same stamp (only while a manipulation runs; a reset
   teleports the object, which the tracker needs ~0.2 s to re-lock onto, so each manipulation
   starts 0.5 s after its reset), the publication rate, and the latency from exposure to the
   published pose: the camera model's exposure-to-delivery time (45 ms of simulated time) plus
   the measured wall time from the frame's arrival to the arrival of the first pose that
   includes it (a pose includes the frames up to ``stamp_s - quality.tag_age_s``). Wall clock
   differences, not stamps against the wall clock: on a loaded machine the sim runs behind real
   time and its stamps with it (up to its 0.25 s re-anchoring limit).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from rg_common import codec, keys
from rg_common.geometry import Pose, quat_angle_between, quat_from_rotvec
from rg_common.messages import CameraImage, ManipulateReply, ManipulateRequest, ObjectPose, ResetReply, ResetRequest
from rg_common.zconfig import make_config
from rg_lab.eval.trials import draw_pairs
from rg_lab.studies.tracking import TrackingSetup, run_episode
from rg_stack.clients import call

ROOT = Path(__file__).resolve().parents[1]
RELOCK_WAIT_S = 0.5
CAMERA_LATENCY_S = TrackingSetup().camera_latency_s


def stats(a: np.ndarray, scale: float) -> dict:
    a = np.asarray(a) * scale
    return {"median": round(float(np.median(a)), 4), "p95": round(float(np.percentile(a, 95)), 4),
            "max": round(float(np.max(a)), 4), "n": int(a.size)}


def in_process(pairs: int, seed: int) -> dict:
    rows = []
    pe, re_, pn, rn, stale = [], [], [], [], []
    t0 = time.perf_counter()
    for i, (start, goal) in enumerate(draw_pairs("cube", pairs, seed)[0]):
        truth = run_episode("cube", start, goal, seed + i, "truth")
        tr = run_episode("cube", start, goal, seed + i, "tracker")
        pe.append(tr.pos_err_m), re_.append(tr.rot_err_rad), pn.append(tr.pos_err_now_m), rn.append(tr.rot_err_rad)
        rn[-1] = tr.rot_err_now_rad
        stale.append(tr.stale[:len(tr.pos_err_m)])
        rows.append({"pair": i, "truth": {"success": truth.success, "termination": truth.termination, "steps": truth.steps},
                     "tracker": {"success": tr.success, "termination": tr.termination, "steps": tr.steps,
                                 "pos_err_median_mm": round(float(np.median(tr.pos_err_m)) * 1e3, 3),
                                 "rot_err_median_deg": round(math.degrees(float(np.median(tr.rot_err_rad))), 3),
                                 "tags_per_frame": round(float(np.mean(tr.tags_per_frame)), 2),
                                 "stale_fraction": round(float(tr.stale.mean()), 4)}})
        print(f"pair {i}: truth {truth.termination:8s} {truth.success!s:5s}  tracker {tr.termination:8s} {tr.success!s:5s}  "
              f"err {rows[-1]['tracker']['pos_err_median_mm']:.2f} mm {rows[-1]['tracker']['rot_err_median_deg']:.2f} deg  "
              f"tags/frame {rows[-1]['tracker']['tags_per_frame']}", flush=True)
    wall = time.perf_counter() - t0
    succ_truth = np.mean([r["truth"]["success"] for r in rows])
    succ_tr = np.mean([r["tracker"]["success"] for r in rows])
    # dropout: the camera blind from 1.0 s to 2.5 s of a 30 deg turn
    goal = Pose.of((0.005, 0.0, 0.0), quat_from_rotvec([0.0, 0.0, math.radians(30)]))
    d = run_episode("cube", Pose.identity(), goal, seed, "tracker", TrackingSetup(dropouts=((1.0, 2.5),)))
    steps = np.arange(len(d.stale))
    blind = (steps * 0.01 > 1.0 + 0.3 + 0.05) & (steps * 0.01 < 2.5)
    return {
        "pairs": pairs, "seed": seed, "wall_s": round(wall, 1),
        "success_truth": float(succ_truth), "success_tracker": float(succ_tr),
        "success_difference_pp": round(100 * float(succ_tr - succ_truth), 1),
        "tracking_error_at_stamp": {"pos_mm": stats(np.concatenate(pe), 1e3), "rot_deg": stats(np.concatenate(re_), 180 / math.pi)},
        "tracking_error_now": {"pos_mm": stats(np.concatenate(pn), 1e3), "rot_deg": stats(np.concatenate(rn), 180 / math.pi)},
        "tracking_error_at_stamp_not_stale": {"pos_mm": stats(np.concatenate(pe)[~np.concatenate(stale)], 1e3),
                                              "rot_deg": stats(np.concatenate(re_)[~np.concatenate(stale)], 180 / math.pi)},
        "stale_fraction": round(float(np.concatenate(stale).mean()), 4),
        "episodes_ended_holding_on_stale": int(sum(r["tracker"]["termination"] == "running" and r["tracker"]["stale_fraction"] > 0.2
                                                   for r in rows)),
        "dropout_episode": {"dropout_s": [1.0, 2.5], "stale_fraction_while_blind": round(float(d.stale[blind].mean()), 3),
                            "rot_err_max_while_blind_deg": round(math.degrees(float(d.rot_err_rad[blind].max())), 3),
                            "success": d.success, "termination": d.termination},
        "rows": rows,
    }


def live(seconds: float) -> dict:
    port = 7600 + os.getpid() % 300
    ep = f"tcp/127.0.0.1:{port}"
    up = subprocess.Popen([sys.executable, "-m", "rg_stack", "up", "--tracking", "tags-imu", "--only", "sim,tracker,controller",
                           "--listen", ep], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lock = threading.Lock()
    truth: dict[int, Pose] = {}
    poses: list[tuple[float, ObjectPose]] = []
    frames: dict[int, float] = {}  # exposure stamp (1e-4 s) -> wall arrival
    truth_arrival: dict[int, float] = {}
    windows: list[tuple[float, float]] = []
    try:
        line = ""
        deadline = time.monotonic() + 90
        while "all services alive" not in line and time.monotonic() < deadline:
            line = up.stdout.readline()
            if not line and up.poll() is not None:
                raise RuntimeError("rg up exited")
        with zenoh.open(make_config(connect=[ep])) as s:
            def on_truth(sample):
                m = codec.decode(ObjectPose, sample.payload.to_bytes())
                with lock:
                    truth[round(m.stamp_s * 1e4)] = m.pose
                    truth_arrival[round(m.stamp_s * 1e4)] = time.time()

            def on_pose(sample):
                m = codec.decode(ObjectPose, sample.payload.to_bytes())
                with lock:
                    poses.append((time.time(), m))

            def on_image(sample):
                m = codec.decode(CameraImage, sample.payload.to_bytes())
                with lock:
                    frames[round(m.stamp_s * 1e4)] = time.time()

            subs = [s.declare_subscriber(keys.state_object_pose_truth(), on_truth),
                    s.declare_subscriber(keys.state_object_pose(), on_pose),
                    s.declare_subscriber(keys.state_camera_image(), on_image)]
            try:
                t_end = time.monotonic() + seconds
                goals = [(0.0, 0.0, 30.0, 0.004), (0.0, 0.0, -30.0, -0.004), (20.0, 0.0, 0.0, 0.0), (0.0, -20.0, 0.0, 0.003)]
                done = []
                k = 0
                while time.monotonic() < t_end:
                    call(s, keys.srv_sim_reset(), ResetRequest("cube", Pose.identity(), k), ResetReply, 30.0)
                    time.sleep(RELOCK_WAIT_S)
                    rx, ry, rz, dx = goals[k % len(goals)]
                    goal = Pose.of((dx, 0.0, 0.0), quat_from_rotvec(np.radians([rx, ry, rz])))
                    w0 = time.time()
                    r = call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=False, timeout_s=20.0),
                             ManipulateReply, 30.0)
                    windows.append((w0, time.time()))
                    done.append({"goal_rotvec_deg": [rx, ry, rz], "success": r.success, "reason": r.reason, "steps": r.steps})
                    k += 1
            finally:
                for sub in subs:
                    sub.undeclare()
    finally:
        import signal
        os.killpg(up.pid, signal.SIGTERM)
        up.wait(timeout=20)
    with lock:
        pe, re_ = [], []
        lat = {}
        behind_sim = []
        for wall, m in poses:
            k = round(m.stamp_s * 1e4)
            ref = truth.get(k)
            manipulating = any(a <= wall <= b for a, b in windows)
            if ref is not None and m.quality is not None and not m.quality.stale and manipulating:
                pe.append(np.linalg.norm(m.pose.position - ref.position))
                re_.append(quat_angle_between(m.pose.quat, ref.quat))
            if k in truth_arrival:
                behind_sim.append(wall - truth_arrival[k])
            if m.quality is not None:
                tag_stamp = round((m.stamp_s - m.quality.tag_age_s) * 1e4)
                if tag_stamp in frames and tag_stamp not in lat:
                    lat[tag_stamp] = wall - frames[tag_stamp]
        walls = np.array([w for w, _ in poses])
    span = walls.max() - walls.min()
    return {
        "seconds": seconds, "manipulations": done, "poses": len(poses), "frames": len(frames),
        "publish_rate_hz": round(len(poses) / span, 1),
        "tracking_error_at_stamp": {"pos_mm": stats(np.array(pe), 1e3), "rot_deg": stats(np.array(re_), 180 / math.pi)},
        "camera_exposure_to_delivery_ms (sim model)": CAMERA_LATENCY_S * 1e3,
        "frame_arrival_to_pose_ms": stats(np.array(list(lat.values())), 1e3),
        "latency_exposure_to_pose_ms": stats(np.array(list(lat.values())) + CAMERA_LATENCY_S, 1e3),
        "pose_behind_sim_state_ms": stats(np.array(behind_sim), 1e3),
        "frames_with_a_pose": len(lat),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pairs", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--live-s", type=float, default=20.0, help="seconds of the live part (0: skip it)")
    p.add_argument("--skip-in-process", action="store_true")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_tracker.json")
    a = p.parse_args(argv)
    res: dict = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "date": time.strftime("%Y-%m-%d")}
    if a.out.exists():
        res = {**json.loads(a.out.read_text()), **res}
    if not a.skip_in_process:
        res["in_process"] = in_process(a.pairs, a.seed)
        print(json.dumps({k: v for k, v in res["in_process"].items() if k != "rows"}, indent=1))
    if a.live_s > 0:
        res["live"] = live(a.live_s)
        print(json.dumps(res["live"], indent=1))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=1) + "\n")
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
