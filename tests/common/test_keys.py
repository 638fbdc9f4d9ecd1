import pytest

from rg_common import keys


def test_contract_keys():
    assert keys.cmd_joints() == "rg/rg3/cmd/joints"
    assert keys.state_rollers("h2") == "rg/h2/state/rollers"
    assert keys.state_object_pose() == "rg/rg3/state/object_pose"
    assert keys.srv_plan() == "rg/rg3/srv/plan"
    assert keys.srv_manipulate() == "rg/rg3/srv/manipulate"
    assert keys.srv_sim_reset() == "rg/rg3/srv/sim/reset"
    assert keys.alive("sim") == "rg/rg3/alive/sim"
    assert keys.all_keys() == "rg/rg3/**"


@pytest.mark.parametrize("bad", ["a/b", "*", "", "x y", "**"])
def test_hand_ids_cannot_inject_wildcards(bad):
    with pytest.raises(ValueError):
        keys.root(bad)


def test_project_keys_follow_the_scheme():
    for key, _ in keys.table():
        parts = key.split("/")
        assert parts[:2] == ["rg", "rg3"]
        assert parts[2] in {"cmd", "state", "event", "srv", "alive"}
