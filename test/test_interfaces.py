"""Every message and service of shared/INTERFACES.md matches the generated classes.

The contract is parsed from ../shared/INTERFACES.md when it is there (the
source of truth); a copy of its definitions below keeps the check working
on a clone without shared/.
"""
import re
from pathlib import Path

import pytest

import tradedctl.msg as M
import tradedctl.srv as S

CONTRACT = Path(__file__).resolve().parents[1].parent / "shared" / "INTERFACES.md"
EMBEDDED = """
# ObjectOri.msg
string package
string directory
string name
# ObjectState.msg
string name
ObjectOri ori
geometry_msgs/PoseStamped pose
geometry_msgs/TwistStamped velocity
# ObjectsState.msg
int32 active_object_id
ObjectState[] objects_state
# Hand.msg
std_msgs/Header header
bool is_present
float32 confidence
float32 roll
float32 pitch
float32 yaw
geometry_msgs/Vector3 direction
geometry_msgs/Vector3 normal
float32 grab_strength
float32 pinch_strength
float32[] palm_velocity
geometry_msgs/Point palm_center
# Intent.msg
std_msgs/Header header
string[] object_names
float32[] object_probabilities
string[] directions
float32[] direction_probabilities
string object_name
string direction
uint32 consecutive
bool goal_identified
# RunObjectTracker.srv
ObjectState object_state
---
bool success
string message
# RunMultiObjectTracker.srv
ObjectState[] objects
---
bool success
string message
# FindObjects.srv
string[] names
---
bool success
string message
ObjectState[] found_objects
float32[] scores
# PlanGrasp.srv
string object_name
string direction
string motion
bool execute
---
bool success
string message
trajectory_msgs/JointTrajectory trajectory
float32 planning_time
float32 min_clearance
# ExecuteTrajectory.srv
trajectory_msgs/JointTrajectory trajectory
---
bool success
string message
# TrackStatus.msg
std_msgs/Header header
string[] names
float32[] confidence
bool[] lost
float32[] seconds_unsupported
# TradedControlStatus.msg
std_msgs/Header header
string mode
string phase
uint32 pick
uint32 picks_total
string object_name
string direction
string message
string[] unavailable
# SetObjectPose.srv
string name
geometry_msgs/Pose pose
---
bool success
string message
"""


def parse(text):
    """{'Name.msg': [(type, name), ...], 'Name.srv': ([...], [...])}"""
    defs, cur = {}, None
    for line in text.splitlines():
        line = line.strip()
        m = re.match(r"#\s*(\w+\.(msg|srv))\b", line)
        if m:
            cur = m.group(1)
            defs[cur] = [[]] if cur.endswith(".srv") else []
            continue
        if cur is None or not line or line.startswith("#") or line.startswith("```"):
            if line.startswith("```"):
                cur = None
            continue
        if line == "---":
            defs[cur].append([])
            continue
        parts = line.split()
        if len(parts) < 2:
            continue
        target = defs[cur][-1] if cur.endswith(".srv") else defs[cur]
        target.append((parts[0], parts[1]))
    return defs


def contract():
    if CONTRACT.is_file():
        text = CONTRACT.read_text()
        blocks = re.findall(r"```\n(.*?)```", text, re.S)
        return parse("\n".join(b for b in blocks if ".msg" in b or ".srv" in b))
    return parse(EMBEDDED)


def norm(t):
    base = t.replace("[]", "")
    if "/" not in base and base[0].isupper():
        t = "tradedctl/" + t
    return t.replace("Header", "std_msgs/Header") if t.startswith("Header") else t


def fields(cls):
    return list(zip(cls._slot_types, cls.__slots__))


DEFS = contract()


def test_contract_found_everything():
    assert set(DEFS) == {"ObjectOri.msg", "ObjectState.msg", "ObjectsState.msg", "Hand.msg",
                         "Intent.msg", "RunObjectTracker.srv", "RunMultiObjectTracker.srv",
                         "FindObjects.srv", "PlanGrasp.srv", "ExecuteTrajectory.srv",
                         "TrackStatus.msg", "TradedControlStatus.msg", "SetObjectPose.srv"}


@pytest.mark.parametrize("name", sorted(DEFS))
def test_definition_matches_generated(name):
    stem = name.split(".")[0]
    if name.endswith(".msg"):
        want = [(norm(t), n) for t, n in DEFS[name]]
        assert fields(getattr(M, stem)) == want
    else:
        req, resp = DEFS[name]
        srv = getattr(S, stem)
        assert fields(srv._request_class) == [(norm(t), n) for t, n in req]
        assert fields(srv._response_class) == [(norm(t), n) for t, n in resp]
