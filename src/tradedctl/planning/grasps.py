"""Grasp poses of the seven objects for Baxter's electric gripper.

The TCP frame is ``right_gripper`` (0.27125 m out of the wrist): its z axis
is the approach direction (from the gripper toward the object), its y axis
the axis along which the fingers close. The finger pads (half-round tips)
cover the last 3.7 cm before the TCP; the fingers reach 5 mm beyond it.
Fully open, the tips leave a **4.6 cm** gap and the finger boxes 6.0 cm
(measured with pybullet on the URDF; fully closed: 0.45 cm).

What fits between the fingers, and how each object is taken
(object frame = centre of the bottom face, z up):

========  ==================  ==============================================
object    width across tips   grasp point (TCP) and closing axis
========  ==================  ==============================================
cube      4.0 cm  (fits)      top: centre, TCP 1.7 cm above the table (1.87 after
                              the finger clearance rule below), closing along a
                              face normal; right: TCP at 2.2 cm.
sphere    4.0 cm  (fits)      top: centre, TCP 1.7 cm up, any yaw; right: 2.2 cm.
lego_toy  3.2 cm  (fits)      top: centre, TCP 1.7 cm up (right: 2.2 cm), closing along the
                              brick's short (y) side.
cup       wall 4 mm (fits)    rim pinch: one finger inside, one outside the
                              wall at r = 3.8 cm, TCP 3 cm below the rim,
                              closing radially; never on the handle (+x).
bowl      wall 5 mm (fits)    rim pinch at r = 7.25 cm, TCP 2.5 cm below the
                              rim (z 3.5 cm).
jug       wall 4 mm (fits)    rim pinch at r = 3.7 cm, TCP 3 cm below the rim
                              (z 15 cm); not on the handle (-x) or lip (+x).
teapot    knob 2.4 cm (fits)  the lid knob's upper half, TCP at z 12.4 cm (top;
                              12.5 cm side): the sim's collision hull of the
                              body rises conically to the knob, 4.5 cm wide at
                              11.8 cm, so lower the open fingers pushed it away.
========  ==================  ==============================================

Directions (base frame: x forward, y left, z up):

* ``top``: the gripper points straight down (TCP z = -z_base); the yaw of
  the closing axis is free where the object allows (candidates every 30 deg).
* ``right``: approached from the robot's right side, moving toward +y.
  Baxter cannot bring its wrist horizontal next to the table (the 6 cm wrist
  cylinder would sink into it; baxter-planning-intent.md section 7 measured
  0/22 plain horizontal side grasps), so the side grasp is defined with a
  **bounded tilt and azimuth**: approach a = (sin psi cos theta,
  cos psi cos theta, -sin theta) with the downward tilt theta in
  [35, 80] deg and the azimuth psi in [-20, 40] deg from +y toward +x (the
  arm comes in from the right-rear, where it reaches). For compact objects
  the closing axis is horizontal and perpendicular to the approach; for the
  rim pinches (cup, bowl, jug) the fingers straddle the rim at its point
  nearest to the gripper (or up to 50 deg round the rim from it, where
  the jug's handle or lip faces the arm), closing along the wall normal
  projected perpendicular to the approach (tilt >= 50 deg so the pads reach over the
  rim). The teapot knob is taken the compact way. The brick closes along
  its short side only (the closing axis within 25 deg of it), which for
  some yaws needs the steeper 75 deg tilt.

Compact objects' grasp points are raised (by at most 1.5 cm) where a tilted
approach would bring the open fingers closer than 1.35 cm to the table.
Perceived poses are tilted by the tracker's error: ``upright_pose`` first
takes the cube's and sphere's frame axis nearest the vertical as their up
axis (their tracked orientation may be any of the cube's 24 symmetric
ones), then turns a pose within ``UPRIGHT_TOLERANCE`` (15 deg) of upright
to exactly upright about the object's centre, keeping its yaw, and one
within 2.5 cm of the table top onto it; the planner plans with these poses
and the grasp candidates are built from them (a tilted cube got no top grasp at all,
its closing axis tipped the fingers into the table).
Every candidate carries the pre-grasp pose 10 cm back along the approach.
The planner tries the candidates in order of joint-space distance of their
IK solutions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scipy.spatial.transform import Rotation

from tradedctl.geometry import make_pose
from tradedctl.scene import workspace
from tradedctl.scene.catalogue import spec

#: Perceived poses within this tilt of upright are taken as upright (tracker error).
UPRIGHT_TOLERANCE = np.deg2rad(15.0)
#: Upright perceived poses this close to the table top are taken as standing on it
#: (the tracker's height error; a cube 1 cm too low left no grasp clear of the table).
TABLE_SNAP = 0.025
#: Objects whose frame may come in any cube-symmetric orientation.
_CUBE_SYMMETRIC = ("cube", "sphere")

DIRECTIONS = ("top", "right")
#: Points bounding the open fingers near their ends, in the TCP frame (from the URDF:
#: finger boxes and tip cylinders at full opening).
FINGER_END_POINTS = np.array([[x, y, z] for x in (-0.008, 0.008) for y in (-0.0433, -0.024, 0.024, 0.0433)
                              for z in (-0.04, 0.0052)])
#: Open fingers stay this far above the table at the grasp (compact objects are
#: taken higher when the approach tilts the fingers down).
FINGER_TABLE_CLEARANCE = 0.0135
MAX_RAISE = 0.015
PRE_GRASP_DISTANCE = 0.10
TIP_GAP_OPEN = 0.046

# (kind, params): kind "centre" (compact), "rim" (pinch at radius r)
_FEATURES = {
    "cube": dict(kind="centre", z_top=0.017, z_side=0.022, width=0.040, sym=90),
    "sphere": dict(kind="centre", z_top=0.017, z_side=0.022, width=0.040, sym=None),
    "lego_toy": dict(kind="centre", z_top=0.017, z_side=0.022, width=0.032, sym=180, axis=(0, 1)),
    "cup": dict(kind="rim", r=0.038, z=0.070, width=0.004, forbid=(0.0,)),
    "bowl": dict(kind="rim", r=0.0725, z=0.035, width=0.005, forbid=()),
    "jug": dict(kind="rim", r=0.037, z=0.150, width=0.004, forbid=(0.0, np.pi)),
    "teapot": dict(kind="centre", z_top=0.124, z_side=0.125, width=0.024, sym=None),
}
TOP_YAWS = np.deg2rad(np.arange(0, 180, 30))
SIDE_TILTS = np.deg2rad([35, 50, 65, 80])
RIM_SIDE_TILTS = np.deg2rad([50, 65, 80])
SIDE_AZIMUTHS = np.deg2rad([-20, 0, 20, 40])
#: Side rim pinches: rim points this far round from the one nearest the gripper.
RIM_SIDE_OFFSETS = np.deg2rad([0, 25, -25, 50, -50])


@dataclass
class GraspPose:
    T_grasp: np.ndarray          # base-frame TCP pose at the grasp
    T_pre: np.ndarray            # base-frame TCP pose 10 cm back
    label: str
    fits: bool                   # the feature fits between the open fingers


def tcp_frame(approach, closing, position) -> np.ndarray:
    z = np.asarray(approach, dtype=float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, dtype=float)
    y = y - z * (y @ z)
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return make_pose(np.column_stack([x, y, z]), position)


def _pre(T, dist=PRE_GRASP_DISTANCE):
    P = T.copy()
    P[:3, 3] = T[:3, 3] - dist * T[:3, 2]
    return P


def _side_approach(psi, theta):
    return np.array([np.sin(psi) * np.cos(theta), np.cos(psi) * np.cos(theta), -np.sin(theta)])


def _clear_table(T, table_z=workspace.TABLE_TOP_Z):
    """Raise a grasp pose so that the open fingers clear the table; None if more than MAX_RAISE."""
    z = (FINGER_END_POINTS @ T[:3, :3].T + T[:3, 3])[:, 2].min()
    need = table_z + FINGER_TABLE_CLEARANCE - z
    if need <= 0:
        return T
    if need > MAX_RAISE:
        return None
    T = T.copy()
    T[2, 3] += need
    return T


def upright_pose(name: str, T_base_obj, table_z: float | None = workspace.TABLE_TOP_Z,
                 tolerance: float = UPRIGHT_TOLERANCE) -> np.ndarray:
    """The perceived pose ``T_base_obj`` made upright about the object's centre when it
    is within ``tolerance`` (rad) of it (for the cube and sphere after picking the
    frame axis nearest the vertical as z), and then standing on the table (origin at
    ``table_z``) when it is within ``TABLE_SNAP`` of it; other poses come back unchanged."""
    T = np.asarray(T_base_obj, dtype=float)
    R, o = T[:3, :3], T[:3, 3]
    h = float(spec(name).extents[2])
    centre = o + R[:, 2] * (h / 2)
    if name in _CUBE_SYMMETRIC:
        k = int(np.argmax(np.abs(R[2, :])))
        z = np.sign(R[2, k]) * R[:, k]
        x = R[:, (k + 1) % 3]
        R = np.column_stack([x, np.cross(z, x), z])
    upright = np.arccos(np.clip(R[2, 2], -1.0, 1.0)) <= tolerance
    if upright:
        # the smallest rotation taking z to the vertical, then the yaw of the result
        axis = np.cross(R[:, 2], [0.0, 0.0, 1.0])
        n = np.linalg.norm(axis)
        if n > 1e-12:
            ang = np.arctan2(n, R[2, 2])
            R = Rotation.from_rotvec(axis / n * ang).as_matrix() @ R
        yaw = np.arctan2(R[1, 0], R[0, 0])
        R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    o = centre - R[:, 2] * (h / 2)
    if upright and table_z is not None and abs(o[2] - table_z) <= TABLE_SNAP:
        o[2] = table_z
    return make_pose(R, o)


def feature(name: str) -> dict:
    spec(name)  # ValueError for unknown names
    return _FEATURES[name]


def _rim_point(f: dict, R, o, phi):
    """(radial direction, point) of the rim at object-frame angle ``phi`` (base
    frame), or None within 40 deg of a forbidden angle (handle, lip)."""
    if any(abs(np.angle(np.exp(1j * (phi - fb)))) < np.deg2rad(40) for fb in f["forbid"]):
        return None
    radial = R @ np.array([np.cos(phi), np.sin(phi), 0.0])
    return radial, o + R @ np.array([f["r"] * np.cos(phi), f["r"] * np.sin(phi), f["z"]])


def grasp_candidates(name: str, T_base_obj, direction: str):
    """All grasp poses of object ``name`` at ``T_base_obj`` for ``direction``."""
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown direction {direction!r}; known: {', '.join(DIRECTIONS)}")
    f = feature(name)
    T = upright_pose(name, T_base_obj)
    R, o = T[:3, :3], T[:3, 3]
    fits = f["width"] <= TIP_GAP_OPEN
    out = []
    down = np.array([0.0, 0.0, -1.0])
    if f["kind"] == "centre":
        if direction == "top":
            p = o + R @ np.array([0, 0, f["z_top"]])
            if "axis" in f:
                base_axis = R @ np.array([*f["axis"], 0.0])
                yaws = [0.0, np.pi]
            elif f["sym"] == 90:
                base_axis = R @ np.array([1.0, 0, 0])
                yaws = [0.0, np.pi / 2, np.pi, 3 * np.pi / 2]
            else:
                base_axis = np.array([1.0, 0, 0])
                yaws = list(TOP_YAWS) + list(TOP_YAWS + np.pi)
            for yw in yaws:
                c, s = np.cos(yw), np.sin(yw)
                closing = np.array([c * base_axis[0] - s * base_axis[1],
                                    s * base_axis[0] + c * base_axis[1], 0.0])
                Tg = _clear_table(tcp_frame(down, closing, p))
                if Tg is not None:
                    out.append(GraspPose(Tg, _pre(Tg), f"top yaw {np.rad2deg(yw):.0f}", fits))
        else:
            p = o + R @ np.array([0, 0, f["z_side"]])
            tilts = list(SIDE_TILTS) + ([np.deg2rad(75)] if "axis" in f else [])
            for th in tilts:
                for psi in SIDE_AZIMUTHS:
                    a = _side_approach(psi, th)
                    closing_h = np.cross(np.array([0, 0, 1.0]), a)
                    if "axis" in f:  # the brick: close along its short side only
                        ax = R @ np.array([*f["axis"], 0.0])
                        closing_h = ax - a * (ax @ a)
                        if np.linalg.norm(closing_h) < 0.9:
                            continue
                    for sgn in (1.0, -1.0):
                        Tg = _clear_table(tcp_frame(a, sgn * closing_h, p))
                        if Tg is None:
                            continue
                        out.append(GraspPose(Tg, _pre(Tg), f"right tilt {np.rad2deg(th):.0f} "
                                             f"az {np.rad2deg(psi):.0f}", fits))
    else:  # rim pinch
        if direction == "top":
            for phi in np.deg2rad(np.arange(0, 360, 30)):
                rim = _rim_point(f, R, o, phi)
                if rim is None:
                    continue
                radial, p = rim
                for sgn in (1.0, -1.0):
                    Tg = tcp_frame(down, sgn * radial, p)
                    out.append(GraspPose(Tg, _pre(Tg), f"top rim {np.rad2deg(phi):.0f}", fits))
        else:
            for th in RIM_SIDE_TILTS:
                for psi in SIDE_AZIMUTHS:
                    a = _side_approach(psi, th)
                    ah = a[:2] / np.linalg.norm(a[:2])
                    # rim point nearest the incoming gripper (object frame angle), else the
                    # first allowed one up to 50 deg round the rim (handle / lip facing the arm)
                    rl0 = R.T @ -np.array([ah[0], ah[1], 0.0])
                    phi0 = np.arctan2(rl0[1], rl0[0])
                    for off in RIM_SIDE_OFFSETS:
                        rim = _rim_point(f, R, o, phi0 + off)
                        if rim is None:
                            continue
                        radial_b, p = rim
                        for sgn in (1.0, -1.0):
                            Tg = tcp_frame(a, sgn * radial_b, p)
                            out.append(GraspPose(Tg, _pre(Tg), f"right rim tilt {np.rad2deg(th):.0f} "
                                                 f"az {np.rad2deg(psi):.0f} off {np.rad2deg(off):.0f}",
                                                 fits))
                        break   # the first allowed rim point only
    return out
