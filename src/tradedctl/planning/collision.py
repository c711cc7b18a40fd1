"""The planner's collision model on python-fcl: arm bodies, table, objects.

* Robot bodies are the URDF's own collision primitives of the planning arm
  (cylinders of the links, the gripper-base cylinder, the finger boxes and
  tip cylinders), read from the same ``baxter.urdf`` the sim loads, posed by
  ``kinematics.ArmKinematics``. A held object becomes one more robot body.
* Obstacles: the table top (a box from ``scene.workspace``) and each object
  as the convex hull of its catalogue mesh at the pose the tracker reports
  (a hull is conservative for the cup/bowl/jug cavities; the grasp target's
  cavity is reached only by the fingers, which are exempt from the target
  during the final approach).
* ``distances`` returns, for a batch of configurations, every (body,
  obstacle) pair closer than an activation distance, with fcl's signed
  distance, the witness point on the body and the unit normal (obstacle ->
  body), so that ``d(q) >= margin`` linearises to
  ``d + n^T J_body(p) dq >= margin``. A cheap bounding-sphere / AABB cull
  (numpy) keeps the fcl calls to the few pairs that matter.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np

from tradedctl.geometry import make_pose, rpy_matrix
from tradedctl.planning.kinematics import ArmKinematics
from tradedctl.scene import baxter, workspace

FINGER_LINKS_RIGHT = ("r_gripper_l_finger", "r_gripper_r_finger", "r_gripper_l_finger_tip",
                      "r_gripper_r_finger_tip")
FINGER_LINKS = {"right": FINGER_LINKS_RIGHT,
                "left": tuple(s.replace("r_gripper", "l_gripper") for s in FINGER_LINKS_RIGHT)}
#: Links of the arm that carry collision shapes, shoulder to fingertips.
ARM_LINK_SUFFIXES = ("upper_shoulder", "lower_shoulder", "upper_elbow", "upper_elbow_visual",
                     "lower_elbow", "upper_forearm", "upper_forearm_visual", "lower_forearm",
                     "wrist", "hand_link", "gripper_base_link")
#: Links of the gripper base and hand (with the fingers: ``Body.is_gripper``).
GRIPPER_LINK_SUFFIXES = ("gripper_base_link", "hand_link")


@dataclass
class Body:
    """One collision body attached to a robot link."""
    name: str
    link: str
    offset: np.ndarray          # link -> body (4x4)
    geom: object                # fcl geometry
    radius: float               # bounding-sphere radius about the body origin
    is_finger: bool = False
    is_held: bool = False
    shape: tuple = ()           # (URDF geometry tag, sizes) for other tools (KOMO)
    obj: fcl.CollisionObject = field(default=None, repr=False)

    def __post_init__(self):
        self.obj = fcl.CollisionObject(self.geom, fcl.Transform())

    @property
    def is_gripper(self) -> bool:
        """A finger, the gripper base or the hand: the bodies the TCP pose fixes."""
        return self.is_finger or self.link.endswith(GRIPPER_LINK_SUFFIXES)


@dataclass
class Obstacle:
    name: str
    T: np.ndarray               # base pose of the geometry frame
    geom: object
    lo: np.ndarray              # base-frame AABB
    hi: np.ndarray
    ignore_links: frozenset = frozenset()   # robot links not checked against this obstacle
    obj: fcl.CollisionObject = field(default=None, repr=False)

    def __post_init__(self):
        self.obj = fcl.CollisionObject(self.geom, fcl.Transform(self.T[:3, :3], self.T[:3, 3]))


def fcl_convex(vertices, faces) -> fcl.Convex:
    faces = np.asarray(faces, dtype=np.int64)
    flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
    return fcl.Convex(np.asarray(vertices, dtype=float), len(faces), flat)


def _geom(c: baxter.CollisionInfo):
    """(fcl geometry, bounding radius) of a URDF collision primitive."""
    if c.shape == "cylinder":
        L, r = c.sizes
        return fcl.Cylinder(r, L), float(np.hypot(r, L / 2))
    if c.shape == "box":
        return fcl.Box(*c.sizes), 0.5 * float(np.linalg.norm(c.sizes))
    if c.shape == "sphere":
        r = c.sizes[0]
        return fcl.Sphere(r), r
    raise ValueError(f"unsupported collision geometry {c.shape}")


def robot_bodies(arm: str = "right"):
    """Bodies of the arm from the URDF's collision elements (``baxter.collisions``)."""
    links = {f"{arm}_{s}" for s in ARM_LINK_SUFFIXES} | set(FINGER_LINKS[arm])
    out = []
    for c in baxter.collisions():
        if c.link not in links:
            continue
        geom, rad = _geom(c)
        out.append(Body(f"{c.link}#{c.index}", c.link, make_pose(rpy_matrix(*c.rpy), c.xyz), geom, rad,
                        is_finger=c.link in FINGER_LINKS[arm], shape=(c.shape, list(c.sizes))))
    return out


_ROBOT_HULLS = {}


def robot_fixed_hulls():
    """{link: (vertices, faces)} convex hulls of the torso and pedestal collision meshes as
    pybullet loads them (cached in the tradedctl cache; read once with a private pybullet
    client, since trimesh cannot read the DAE files without pycollada)."""
    if _ROBOT_HULLS:
        return _ROBOT_HULLS
    cache = baxter.cache_dir() / "baxter_fixed_hulls.npz"
    if cache.is_file():
        data = np.load(cache)
        names = [str(n) for n in data["names"]]
        for n in names:
            _ROBOT_HULLS[n] = np.asarray(data[f"v_{n}"])
    else:
        import pybullet as p
        cid = p.connect(p.DIRECT)
        try:
            rid = p.loadURDF(str(baxter.urdf_path()), useFixedBase=True, physicsClientId=cid)
            idx = {p.getJointInfo(rid, i, physicsClientId=cid)[12].decode(): i
                   for i in range(p.getNumJoints(rid, physicsClientId=cid))}
            for n in ("torso", "pedestal"):
                _, v = p.getMeshData(rid, idx[n], flags=p.MESH_DATA_SIMULATION_MESH, physicsClientId=cid)
                _ROBOT_HULLS[n] = np.asarray(v, dtype=float)
        finally:
            p.disconnect(cid)
        tmp = cache.with_suffix(".tmp.npz")
        np.savez(tmp, names=np.array(list(_ROBOT_HULLS)), **{f"v_{n}": v for n, v in _ROBOT_HULLS.items()})
        tmp.replace(cache)
    return _ROBOT_HULLS


_FIXED_OBST = {}


def robot_fixed_obstacles(arm: str = "right"):
    """Torso and pedestal as convex obstacles (base frame; both links sit at the base origin)
    for the planning arm from the elbow on (the shoulder links touch the torso by design)."""
    if arm not in _FIXED_OBST:
        from scipy.spatial import ConvexHull
        out = []
        ignore = frozenset({f"{arm}_upper_shoulder", f"{arm}_lower_shoulder"})
        for n, v in robot_fixed_hulls().items():
            h = ConvexHull(v)
            vv = v[h.vertices]
            remap = {int(k): i for i, k in enumerate(h.vertices)}
            f = np.array([[remap[int(a)] for a in tri] for tri in h.simplices])
            out.append(Obstacle(n, np.eye(4), fcl_convex(vv, f), vv.min(0), vv.max(0), ignore))
        _FIXED_OBST[arm] = out
    return list(_FIXED_OBST[arm])


def table_obstacle() -> Obstacle:
    c, s = workspace.TABLE_CENTER, workspace.TABLE_SIZE
    return Obstacle("table", make_pose(t=c), fcl.Box(*s), c - s / 2, c + s / 2)


_HULLS = {}


def object_hull(name: str):
    """(vertices, faces) of the convex hull of a catalogue object's mesh;
    a box of the catalogue extents if the mesh is missing."""
    if name not in _HULLS:
        import trimesh
        from tradedctl.scene.catalogue import load_mesh, spec
        try:
            h = load_mesh(name).convex_hull
        except Exception:
            e = spec(name).extents
            h = trimesh.creation.box(e).apply_translation((0, 0, e[2] / 2))
        _HULLS[name] = (np.asarray(h.vertices, dtype=float), np.asarray(h.faces))
    return _HULLS[name]


_FCL_HULLS = {}


def object_obstacle(name: str, T_base_obj) -> Obstacle:
    v, f = object_hull(name)
    if name not in _FCL_HULLS:
        _FCL_HULLS[name] = fcl_convex(v, f)
    T = np.asarray(T_base_obj, dtype=float)
    vb = v @ T[:3, :3].T + T[:3, 3]
    return Obstacle(name, T, _FCL_HULLS[name], vb.min(0), vb.max(0))


def held_body(name: str, T_tcp_obj, tcp_link: str) -> Body:
    v, f = object_hull(name)
    T = np.asarray(T_tcp_obj, dtype=float)
    rad = float(np.linalg.norm(v @ T[:3, :3].T + T[:3, 3], axis=1).max())
    # body origin at the TCP: the sphere about it bounds the object
    return Body(f"held:{name}", tcp_link, T, fcl_convex(v, f), rad, is_held=True)


@dataclass
class Contacts:
    """Close pairs of a batch: arrays of equal length K."""
    config: np.ndarray      # (K,) index into the batch
    body: np.ndarray        # (K,) body index
    obstacle: np.ndarray    # (K,) obstacle index
    distance: np.ndarray    # (K,) signed distance
    point: np.ndarray       # (K, 3) witness point on the body (base frame)
    normal: np.ndarray      # (K, 3) unit normal obstacle -> body


class CollisionModel:
    """Robot bodies of one arm against a set of obstacles."""

    def __init__(self, kin: ArmKinematics | None = None, arm: str = "right"):
        self.kin = kin or ArmKinematics(arm)
        self.bodies = robot_bodies(self.kin.arm)
        self.obstacles = []
        self._req = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        self._update_links()

    def _update_links(self):
        self._links = sorted({b.link for b in self.bodies})
        self._link_index = {l: i for i, l in enumerate(self._links)}
        self._body_link = np.array([self._link_index[b.link] for b in self.bodies])
        self._body_joint = np.array([self.kin.link_offset(b.link)[0] for b in self.bodies])
        self._body_off = np.array([b.offset for b in self.bodies])
        self._body_rad = np.array([b.radius for b in self.bodies])

    def set_obstacles(self, obstacles):
        self.obstacles = list(obstacles)

    def add_held(self, body: Body):
        self.bodies = [b for b in self.bodies if not b.is_held] + [body]
        self._update_links()

    def clear_held(self):
        self.bodies = [b for b in self.bodies if not b.is_held]
        self._update_links()

    def body_poses(self, q, frames=None):
        """(frames (N,7,4,4), body poses (N,B,4,4)) for configurations q (N,7)."""
        q = np.atleast_2d(q)
        F = self.kin.joint_frames(q) if frames is None else frames
        L = self.kin.link_poses(q, self._links, F)
        return F, L[:, self._body_link] @ self._body_off[None]

    def distances(self, q, active: float = 0.05, skip=None):
        """Close pairs for configurations q (N, 7).

        ``active``: only pairs whose (culled) distance is below this are
        returned. ``skip(config_idx, body, obstacle) -> bool`` drops pairs
        (e.g. the fingers against the target during the approach).
        Returns (Contacts, frames, body poses).
        """
        F, P = self.body_poses(q)
        N, B = P.shape[:2]
        cfg, bod, obs, dist, pts, nrm = [], [], [], [], [], []
        centres = P[..., :3, 3]
        for oi, o in enumerate(self.obstacles):
            # sphere-vs-AABB lower bound on the distance
            gap = np.maximum(o.lo - centres, 0) + np.maximum(centres - o.hi, 0)
            lb = np.linalg.norm(gap, axis=-1) - self._body_rad[None]
            idx = np.argwhere(lb < active)
            for n, b in idx:
                if skip is not None and skip(n, b, oi):
                    continue
                body = self.bodies[b]
                if o.ignore_links and body.link in o.ignore_links:
                    continue
                T = P[n, b]
                body.obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
                res = fcl.DistanceResult()
                d = fcl.distance(o.obj, body.obj, self._req, res)
                if d >= active:
                    continue
                p_obs, p_body = np.asarray(res.nearest_points[0]), np.asarray(res.nearest_points[1])
                v = p_body - p_obs
                nv = np.linalg.norm(v)
                if nv > 1e-7:
                    v = v / nv * (1.0 if d >= 0 else -1.0)
                else:
                    v = T[:3, 3] - 0.5 * (o.lo + o.hi)
                    v = v / max(np.linalg.norm(v), 1e-9)
                cfg.append(n)
                bod.append(b)
                obs.append(oi)
                dist.append(d)
                pts.append(p_body)
                nrm.append(v)
        c = Contacts(np.array(cfg, dtype=int), np.array(bod, dtype=int), np.array(obs, dtype=int),
                     np.array(dist, dtype=float), np.array(pts, dtype=float).reshape(-1, 3),
                     np.array(nrm, dtype=float).reshape(-1, 3))
        return c, F, P

    def gradients(self, contacts: Contacts, frames) -> np.ndarray:
        """(K, 7) gradients of the signed distances w.r.t. the configuration."""
        if len(contacts.distance) == 0:
            return np.zeros((0, 7))
        J = self.kin.point_jacobian(frames[contacts.config], self._body_joint[contacts.body],
                                    contacts.point)
        return np.einsum("ki,kij->kj", contacts.normal, J)

    def min_distance(self, q, active: float = 0.5, skip=None, obstacle_filter=None):
        """Smallest signed distance over the batch (inf when nothing is within ``active``)."""
        c, _, _ = self.distances(q, active, skip)
        d = c.distance
        if obstacle_filter is not None and len(d):
            d = d[[obstacle_filter(self.obstacles[o].name) for o in c.obstacle]]
        return float(d.min()) if len(d) else float("inf")
