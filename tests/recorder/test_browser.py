"""The web viewer in a real browser: headless Chromium loads a recording through `rg view
--screenshot` and the hand is drawn (its rollers' colour is on the page). Runs where Debian's
`chromium` is installed (`apt-get install chromium`); CI machines without it skip it."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from rg_common import codec, keys
from rg_common import messages as m
from rg_common.geometry import Pose
from rg_recorder.core import Mapper
from rg_recorder.scene import ROLLER_COLOR
from rg_recorder.writer import RerunWriter, SinkOptions, open_recording

HAND = "rg3"
T0 = 1_700_000_000.0


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium (apt-get install chromium)")
def test_headless_chromium_shows_the_hand_of_a_recording(tmp_path):
    from PIL import Image

    from rg_stack.view import screenshot

    rrd = tmp_path / "tiny.rrd"
    writer = RerunWriter(open_recording("roller_grasper", "browser-test", SinkOptions(out=str(rrd))))
    mapper = Mapper(HAND)
    samples = [(keys.state_rollers(HAND), m.RollerState(stamp_s=T0 + 0.05 * i, position=(0.1,) * 9 + (0.0, 0.0, 0.2 * i),
                                                          velocity=(0.0,) * 12)) for i in range(20)]
    samples.append((keys.state_object_pose(HAND), m.ObjectPose(T0 + 0.5, Pose.identity(), "sim", "cube")))
    writer.write([mapper.map_sample(k, codec.encode(msg), T0 + i) for i, (k, msg) in enumerate(samples)])
    writer.close()
    png = screenshot(rrd, tmp_path / "shot.png", wait_s=40.0)
    pixels = np.asarray(Image.open(png).convert("RGB")).reshape(-1, 3).astype(int)
    near = np.linalg.norm(pixels - np.array(ROLLER_COLOR[:3]), axis=1) < 60
    assert near.mean() > 0.005, f"{near.mean():.4f} of the page has the rollers' colour"
