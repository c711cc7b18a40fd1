"""The one Baxter model: Rethink's description as packaged by PyPI's
``example-robot-data`` 6.0.0 (BSD-3; the xacro expanded with the electric
gripper, extended_narrow fingers).

The sim loads this URDF and the planner's kinematics are read from the very
same file, so there is one source of truth. The package's mesh URIs
(``package://example-robot-data/...``) are rewritten to absolute paths in a
cached copy that pybullet can load offline.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

ARMS = ("right", "left")
JOINT_SUFFIXES = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
#: Tool centre point link (between the finger tips) per arm.
TCP_LINK = {"right": "right_gripper", "left": "left_gripper"}
GRIPPER_JOINTS = {"right": ("r_gripper_l_finger_joint", "r_gripper_r_finger_joint"),
                  "left": ("l_gripper_l_finger_joint", "l_gripper_r_finger_joint")}
#: Acceleration limit (rad/s^2) of every arm joint: Rethink's MoveIt config
#: (baxter_moveit_config joint_limits.yaml); the URDF gives none.
ACCELERATION_LIMIT = 1.0

#: Named right-arm poses [s0, s1, e0, e1, w0, w1, w2] (baxter_interface / baxter_tools).
RIGHT_POSES = {
    "neutral": (0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0),
    "untuck": (0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.50),
    "tuck": (1.0, -2.07, -3.0, 2.55, 0.0, 0.01, 0.0),
    # tradedctl's sim start pose: arm out to the side, TCP at base (0.19, -0.69, 0.01),
    # out of the head camera's view of the table (chosen by rendering; sim/world.py)
    "ready": (-0.5, -1.2, 0.0, 2.2, 0.0, 0.6, 0.0),
}


def mirror_to_left(q_right):
    """Left-arm pose mirroring a right-arm pose (negate s0, e0, w0, w2)."""
    q = np.array(q_right, dtype=float)
    q[[0, 2, 4, 6]] *= -1
    return q


def arm_joint_names(arm: str = "right"):
    if arm not in ARMS:
        raise ValueError(f"unknown arm {arm!r}; known: {ARMS}")
    return [f"{arm}_{s}" for s in JOINT_SUFFIXES]


def description_dir() -> Path:
    """Folder of the baxter_description shipped by example-robot-data."""
    import sysconfig
    candidates = [Path(p) / "cmeel.prefix/share/example-robot-data/robots/baxter_description"
                  for p in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}]
    for c in candidates:
        if (c / "urdf" / "baxter.urdf").is_file():
            return c
    raise FileNotFoundError(
        "Baxter description not found: pip install example-robot-data==6.0.0 "
        f"(looked in {', '.join(map(str, candidates))})")


def cache_dir() -> Path:
    d = Path(os.environ.get("TRADEDCTL_CACHE", Path.home() / ".cache" / "tradedctl"))
    d.mkdir(parents=True, exist_ok=True)
    return d


@lru_cache(maxsize=None)
def urdf_path() -> Path:
    """Path of Baxter's URDF with mesh URIs rewritten to absolute paths."""
    src = description_dir()
    text = (src / "urdf" / "baxter.urdf").read_text()
    text = text.replace("package://example-robot-data/robots/baxter_description/", f"{src}/")
    out = cache_dir() / "baxter.urdf"
    if not out.is_file() or out.read_text() != text:
        tmp = out.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(out)
    return out


@dataclass(frozen=True)
class JointInfo:
    name: str
    type: str
    parent: str
    child: str
    xyz: tuple
    rpy: tuple
    axis: tuple
    lower: float
    upper: float
    velocity: float
    effort: float


@lru_cache(maxsize=None)
def _urdf_root():
    return ET.parse(urdf_path()).getroot()


def _origin(e) -> tuple:
    """(xyz, rpy) of a URDF element's ``<origin>`` (zeros where absent)."""
    o = e.find("origin")
    xyz = tuple(float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split())
    rpy = tuple(float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split())
    return xyz, rpy


@lru_cache(maxsize=None)
def joints() -> dict:
    """Every joint of the URDF by name (origins, axes, limits)."""
    out = {}
    for j in _urdf_root().findall("joint"):
        xyz, rpy = _origin(j)
        a = j.find("axis")
        axis = tuple(float(v) for v in (a.get("xyz") if a is not None else "1 0 0").split())
        lim = j.find("limit")
        g = (lambda k, d: float(lim.get(k, d)) if lim is not None else d)
        out[j.get("name")] = JointInfo(j.get("name"), j.get("type"), j.find("parent").get("link"),
                                       j.find("child").get("link"), xyz, rpy, axis,
                                       g("lower", 0.0), g("upper", 0.0), g("velocity", 0.0),
                                       g("effort", 0.0))
    return out


@dataclass(frozen=True)
class CollisionInfo:
    """One ``<collision>`` primitive of a link: its origin and geometry.
    ``sizes``: (length, radius) of a cylinder, the 3 sides of a box, (radius,) of a sphere."""
    link: str
    index: int            # the k-th collision element of the link
    xyz: tuple
    rpy: tuple
    shape: str            # cylinder | box | sphere | mesh
    sizes: tuple


@lru_cache(maxsize=None)
def collisions() -> tuple:
    """Every link's collision primitives, in URDF order (the one reader of them)."""
    out = []
    for link in _urdf_root().findall("link"):
        for k, c in enumerate(link.findall("collision")):
            xyz, rpy = _origin(c)
            g = c.find("geometry")[0]
            sizes = ((float(g.get("length")), float(g.get("radius"))) if g.tag == "cylinder" else
                     tuple(float(v) for v in g.get("size").split()) if g.tag == "box" else
                     (float(g.get("radius")),) if g.tag == "sphere" else ())
            out.append(CollisionInfo(link.get("name"), k, xyz, rpy, g.tag, sizes))
    return tuple(out)


def joint_limits(arm: str = "right"):
    """(lower (7,), upper (7,), velocity (7,)) of one arm, from the URDF."""
    js = joints()
    names = arm_joint_names(arm)
    return (np.array([js[n].lower for n in names]), np.array([js[n].upper for n in names]),
            np.array([js[n].velocity for n in names]))


def named_pose(name: str, arm: str = "right") -> np.ndarray:
    q = np.array(RIGHT_POSES[name], dtype=float)
    return q if arm == "right" else mirror_to_left(q)
