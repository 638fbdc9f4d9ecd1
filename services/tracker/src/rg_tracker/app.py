"""Tracker service: publishes the fused object pose on ``state/object_pose``.

Source ``sim-truth``: relays the simulator's ground truth (``state/sim/object_pose_truth``)
through a noise model. The camera-tag + IMU source of the real hand is not implemented yet.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from rg_common import keys
from rg_common.messages import ObjectPose
from rg_common.runtime import ServiceNode

from .core.noise import NoiseModel, perturb

log = logging.getLogger("rg.tracker")
SOURCES = ("sim-truth", "tags-imu")


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--source", choices=SOURCES, default="sim-truth", help="pose source (default: %(default)s)")
    p.add_argument("--pos-noise-m", type=float, default=0.0, help="Gaussian position noise sigma (m)")
    p.add_argument("--rot-noise-deg", type=float, default=0.0, help="Gaussian rotation noise sigma (deg)")
    p.add_argument("--seed", type=int, default=0, help="noise RNG seed")


class TruthRelay:
    def __init__(self, node: ServiceNode, noise: NoiseModel, seed: int):
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.pub = node.publisher(keys.state_object_pose(node.hand))
        self.relayed = 0
        node.subscribe(keys.state_object_pose_truth(node.hand), ObjectPose, self.on_truth)

    def on_truth(self, msg: ObjectPose, _key: str) -> None:
        pose = perturb(msg.pose, self.noise, self.rng)
        self.pub.put(ObjectPose(msg.stamp_s, pose, "tracker/sim-truth"))
        self.relayed += 1


def make_body(args: argparse.Namespace):
    if args.source == "tags-imu":
        raise SystemExit("rg-tracker: the camera-tag + IMU source is not implemented yet; use --source sim-truth")
    noise = NoiseModel(args.pos_noise_m, np.radians(args.rot_noise_deg))

    def body(node: ServiceNode) -> None:
        TruthRelay(node, noise, args.seed)

    return body
