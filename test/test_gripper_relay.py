"""A real Baxter's gripper behind the planner's SetBool port: baxter_core_msgs' md5 sums and
the relay's judgement of the gripper's states (no master)."""
import json

import pytest

from tradedctl.msg import EndEffectorCommand, EndEffectorState
from tradedctl.ros.gripper_relay import GripperRelayCore

#: baxter_core_msgs' md5 sums, as published in generated code of public Baxter packages
#: (rosserial headers' getMD5)
BAXTER_MD5 = {EndEffectorCommand: "c003234e90416f2ca02ac7837c42cbb7",
              EndEffectorState: "ade777f069d738595bc19e246b8ec7a0"}


@pytest.mark.parametrize("cls", list(BAXTER_MD5))
def test_md5_sums_equal_baxter_core_msgs(cls):
    assert cls._md5sum == BAXTER_MD5[cls]


def _state(**kw):
    s = EndEffectorState(id=131073, enabled=1, calibrated=1, ready=1, moving=0, gripping=0, error=0,
                         position=100.0)
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def test_refuses_without_a_usable_gripper():
    core = GripperRelayCore("relay")
    assert core.command(True, EndEffectorCommand)[0] is None           # no state yet
    for bad, why in ((dict(enabled=0), "enabled"), (dict(calibrated=0), "calibrated"), (dict(error=1), "error")):
        core.on_state(_state(**bad))
        cmd, err = core.command(True, EndEffectorCommand)
        assert cmd is None and why in err
    assert core.sequence == 0                                           # nothing was sent


def test_close_then_open():
    core = GripperRelayCore("relay")
    core.on_state(_state())
    cmd, err = core.command(True, EndEffectorCommand)
    assert err is None and cmd.id == 131073 and cmd.command == "go" and cmd.sender == "relay"
    assert json.loads(cmd.args) == {"position": 0.0} and cmd.sequence == 1
    assert core.result(True) is None                                    # not handled yet
    core.on_state(_state(command_sender="relay", command_sequence=1, moving=1, position=50.0))
    assert core.result(True) is None                                    # still moving
    core.on_state(_state(command_sender="relay", command_sequence=1, gripping=1, position=40.0))
    ok, msg = core.result(True)
    assert ok and "gripping" in msg
    cmd, _ = core.command(False, EndEffectorCommand)
    assert json.loads(cmd.args) == {"position": 100.0} and cmd.sequence == 2
    core.on_state(_state(command_sender="relay", command_sequence=1, gripping=1))   # an old echo
    assert core.result(False) is None
    core.on_state(_state(command_sender="relay", command_sequence=2, position=100.0))
    ok, msg = core.result(False)
    assert ok and "open" in msg


def test_closing_on_nothing_and_errors():
    core = GripperRelayCore("relay")
    core.on_state(_state())
    core.command(True, EndEffectorCommand)
    core.on_state(_state(command_sender="relay", command_sequence=1, position=0.0, missed=1))
    ok, msg = core.result(True)
    assert ok and "nothing" in msg
    core.command(True, EndEffectorCommand)
    core.on_state(_state(command_sender="relay", command_sequence=2, error=1))
    assert core.result(True) == (False, "gripper error")
