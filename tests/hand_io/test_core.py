"""hand_io's pure core and the shared hardware config: conversions, limits, rate limits, the
100 ms command hold, e-stop, the reboot policy, the config template and its validation."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from rg_common import hand, hardware as hw
from rg_common import teensy_protocol as tp

from rg_hand_io.core import CommandFollower, RebootPolicy, ServoReading, assemble, channel_targets, servo_goals

CFG = hw.HardwareConfig()


def test_template_round_trips_to_the_defaults(tmp_path):
    path = tmp_path / "hand.toml"
    path.write_text(hw.template())
    assert hw.load_config(path) == CFG


@pytest.mark.parametrize("edit, words", [
    ('baud = 4000000', "baud = 123"),
    ('bus_watchdog_ms = 80', "bus_watchdog_ms = 30"),
    ('id = 2', "id = 1"),
    ('sign = 1', "sign = 2"),
    ('rate_hz = 400.0', 'rate_hz = "fast"'),
    ('[loop]', "[loop]\nbogus = 1"),
])
def test_bad_configs_are_refused_with_a_reason(tmp_path, edit, words):
    text = hw.template().replace(edit, words, 1)
    assert text != hw.template()
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(hw.ConfigError) as e:
        hw.load_config(path)
    assert str(e.value)


def test_ticks_round_trip_with_offsets_and_signs():
    data = tomllib.loads(hw.template())
    for s in data["dynamixel"]["servo"]:
        s["zero_ticks"], s["sign"] = 1900, -1
    cfg = hw.config_from_dict(data)
    for joint in hw.SERVO_JOINTS:
        spec = hand.joint(joint)
        sc = cfg.servo(joint)
        for q in np.linspace(spec.lower, spec.upper, 9):
            t = hw.joint_to_ticks(sc, q)
            tol = hw.TICK_RAD if spec.unit == "rad" else 1e-4
            assert abs(hw.ticks_to_joint(sc, t) - q) <= tol
    a = cfg.servo("A_base")
    assert hw.joint_to_ticks(a, 0.0) == 1900
    assert hw.joint_to_ticks(a, 0.1) < 1900  # sign -1


def test_palm_goes_through_the_linkage():
    d = CFG.servo("D_base")
    lo, hi = hand.PALM_LIMIT_M
    assert hw.ticks_to_joint(d, d.zero_ticks) == pytest.approx(lo)
    assert hw.ticks_to_joint(d, hw.joint_to_ticks(d, hi)) == pytest.approx(hi, abs=1e-4)
    # velocity through the linkage's jacobian, by finite differences
    t = hw.joint_to_ticks(d, 0.0)
    v = hw.velocity_to_joint(d, 100, t)
    dt = 1e-3
    w = 100 * hw.VELOCITY_UNIT_RAD_S
    dh = hw.ticks_to_joint(d, t + w * dt / hw.TICK_RAD) - hw.ticks_to_joint(d, t)
    assert v == pytest.approx(dh / dt, rel=0.05)


def test_channels_with_sign_and_offset():
    c = hw.ChannelConfig("A_pivot", -1, 0.3)
    assert hw.channel_to_joint(c, hw.joint_to_channel(c, 1.2)) == pytest.approx(1.2)


def _follower():
    f = CommandFollower(CFG)
    f.step(0.0, np.zeros(hand.N_JOINTS))
    return f


def test_follower_rate_limits_and_holds_after_100_ms():
    f = _follower()
    i = hand.JOINT_INDEX["A_roller"]
    assert f.command(["A_roller"], [10.0], 0.0) == ""
    dt = 1.0 / CFG.loop.rate_hz
    d = f.step(dt, None)
    assert d.commanding and d.targets[i] == pytest.approx(CFG.loop.rate_limit["roller"] * dt)
    t = dt
    while t < 0.5:
        t += dt
        d = f.step(t, np.full(hand.N_JOINTS, 0.123))
    # the command went stale at 0.1 s: motion stopped there, targets now follow the devices
    assert not d.commanding and np.all(d.targets == 0.123)


def test_follower_clips_to_the_joint_limits():
    f = _follower()
    i = hand.JOINT_INDEX["A_base"]
    f.command(["A_base"], [5.0], 0.0)
    for k in range(1, 30):
        d = f.step(k * 0.0025, None)
    assert d.targets[i] == pytest.approx(hand.JOINT_UPPER[i])


def test_estop_holds_measured_and_refuses_until_resume():
    f = _follower()
    measured = np.linspace(0, 0.1, hand.N_JOINTS)
    measured[hand.JOINT_INDEX["D_base"]] = 0.0
    f.stop(measured, "test")
    assert "e-stop" in f.command(["A_roller"], [1.0], 0.01)
    d = f.step(0.01, np.ones(hand.N_JOINTS))
    assert np.allclose(d.targets, np.clip(measured, hand.JOINT_LOWER, hand.JOINT_UPPER)) and not d.commanding
    f.resume()
    assert f.command(["A_roller"], [1.0], 0.02) == ""


def test_assemble_and_back():
    q = np.zeros(hand.N_JOINTS)
    q[hand.JOINT_INDEX["B_base"]] = 0.05
    q[hand.JOINT_INDEX["D_base"]] = 0.01
    q[hand.JOINT_INDEX["C_roller"]] = 7.0
    goals = servo_goals(CFG, q)
    chans = channel_targets(CFG, q)
    readings = {j: ServoReading(t, t, 0, 0) for j, t in goals.items()}
    state = tp.State(1, 0, 0, 0, chans, (0.0,) * 8, (0.0,) * 8, chans)
    jv = assemble(CFG, readings, state)
    tol = np.full(hand.N_JOINTS, 1e-6)
    tol[[hand.JOINT_INDEX[j] for j in hw.SERVO_JOINTS]] = hw.TICK_RAD  # one tick (palm: far less)
    assert np.all(np.abs(jv.position - q) <= tol) and np.all(np.abs(jv.target - q) <= tol)


def test_reboot_policy():
    p = RebootPolicy(True, 10.0, {})
    assert p.decide("A_base", 0.0) == "reboot"
    assert p.decide("A_base", 5.0) == "fault"
    assert p.decide("A_base", 20.0) == "reboot"
    assert RebootPolicy(False, 10.0, {}).decide("B_base", 0.0) == "fault"
    assert math.isfinite(CFG.dynamixel.reboot_window_s)
