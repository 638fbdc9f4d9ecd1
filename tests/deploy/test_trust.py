"""rg_common.trust: stack-key tags say which service published a sample; ServiceNode checks them."""

from __future__ import annotations

import os
import time

import pytest
import zenoh

from rg_common import codec, trust
from rg_common.geometry import Pose
from rg_common.messages import ObjectPose
from rg_common.runtime import ServiceNode
from rg_common.zconfig import make_config
from tests.zenoh_helpers import wait_for

KEY = bytes(range(32))
KE = "rg/t/state/object_pose"


def test_a_tag_verifies_and_names_its_service():
    tag = trust.sign(KEY, "tracker", KE, b"payload")
    assert trust.verify(KEY, tag, KE, b"payload") == "tracker"


@pytest.mark.parametrize("key,attachment,key_expr,payload", [
    (bytes(32), None, KE, b"payload"),                                   # another key
    (KEY, "payload2", KE, b"payload"),                                   # another payload
    (KEY, None, "rg/t/state/rollers", b"payload"),                       # another key-expression
    (KEY, b"rg1:sim:" + b"0" * 64, KE, b"payload"),                      # a forged tag
    (KEY, b"", KE, b"payload"), (KEY, b"garbage", KE, b"payload"), (KEY, b"rg1:", KE, b"payload"),
])
def test_anything_but_the_exact_tag_fails(key, attachment, key_expr, payload):
    good = trust.sign(KEY, "tracker", KE, b"payload")
    if attachment is None:
        attachment = good
    elif attachment == "payload2":
        attachment, payload = good, b"payload2"
    assert trust.verify(key, attachment, key_expr, payload) is None


def test_a_renamed_service_in_the_tag_fails():
    tag = trust.sign(KEY, "recorder", KE, b"p")
    assert trust.verify(KEY, tag.replace(b"recorder", b"tracker"), KE, b"p") is None


def test_load_key_from_env_or_file_and_clear_errors(tmp_path):
    assert trust.load_key({}) is None
    assert trust.load_key({trust.ENV_KEY: KEY.hex()}) == KEY
    path = tmp_path / "k"
    trust.write_key_file(str(path), KEY)
    assert path.stat().st_mode & 0o777 == 0o600
    assert trust.load_key({trust.ENV_KEY_FILE: str(path)}) == KEY
    with pytest.raises(FileExistsError):
        trust.write_key_file(str(path), KEY)  # never overwrites a key in place
    for env, words in (({trust.ENV_KEY: "zz"}, "hex"), ({trust.ENV_KEY: "ab" * 8 + "a"}, "hex"),
                       ({trust.ENV_KEY: "ab" * 4}, "at least 16 bytes"),
                       ({trust.ENV_KEY_FILE: str(tmp_path / "missing")}, "No such file")):
        with pytest.raises(trust.StackKeyError, match=words):
            trust.load_key(env)


@pytest.mark.slow
def test_a_node_with_a_key_accepts_only_trusted_tagged_samples(zenoh_router):
    ep = zenoh_router
    got: list[ObjectPose] = []
    with ServiceNode("controller", "t", make_config(connect=[ep]), stack_key=KEY) as node:
        node.subscribe(KE, ObjectPose, lambda m, _k: got.append(m), trusted=frozenset({"tracker"}))
        with ServiceNode("tracker", "t", make_config(connect=[ep]), stack_key=KEY) as tracker, \
                ServiceNode("recorder", "t", make_config(connect=[ep]), stack_key=KEY) as other, \
                ServiceNode("tracker", "t", make_config(connect=[ep]), stack_key=bytes(32)) as wrong_key, \
                zenoh.open(make_config(connect=[ep])) as plain:
            time.sleep(0.3)
            tracker.publisher(KE).put(ObjectPose(1.0, Pose.identity(), "tracker"))
            other.publisher(KE).put(ObjectPose(2.0, Pose.identity(), "tracker"))
            wrong_key.publisher(KE).put(ObjectPose(3.0, Pose.identity(), "tracker"))
            plain.put(KE, codec.encode(ObjectPose(4.0, Pose.identity(), "tracker")))
            assert wait_for(lambda: node.untrusted >= 3, 3.0), node.untrusted
            time.sleep(0.2)
    assert [m.stamp_s for m in got] == [1.0]
    assert node.untrusted == 3


@pytest.mark.slow
def test_run_service_refuses_a_bad_key_clearly():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "rg_controller", "--connect", "tcp/127.0.0.1:1"],
                         env=dict(os.environ, **{trust.ENV_KEY: "not-hex"}), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "stack key" in out.stderr and "hex" in out.stderr
