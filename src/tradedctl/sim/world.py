"""The simulated world: headless pybullet Baxter, a table, the seven objects and the head RGB-D camera.

Usable in-process without ROS (experiments, dataset generation) and wrapped
by the ``sim`` node. pybullet's world frame is tradedctl's ``world`` frame
(the floor); every pose this class returns is in the ``base`` frame
(``T_base_obj``) as the rest of the package uses.

* Baxter: the URDF of ``scene.baxter`` (Rethink's description with the
  electric gripper), fixed base 0.93 m above the floor. Arm joints are
  position-controlled motors (gains below) that track a joint trajectory
  in sim time; gripper fingers are position-controlled with the URDF's
  20 N effort.
* Objects: visual = ``meshes/<name>.obj``; collision = a box / sphere for
  cube / sphere, the convex hull for the lego brick and the V-HACD
  decomposition ``meshes/<name>_vhacd.obj`` for the concave ones.
* Physics: 240 Hz, 30 solver iterations, pyramid friction; objects at rest
  sleep (Bullet deactivation; they wake when touched), which makes a scene
  of seven ~3x cheaper; a grasped object never sleeps.
* Grasp: closing a gripper drives the fingers shut; when both fingers
  touch the same object a fixed constraint between the gripper base link and
  the object is added (friction alone is unreliable in pybullet), so the
  object follows the hand when lifted; opening removes it.
* Camera: ``scene.camera.CameraModel``; the OpenGL view and projection
  matrices are built from its ``K`` and ``T_base_camera`` so that a point
  projected with camera_info + tf lands on the pixel where it is rendered
  (checked against the analytic table-plane depth to < 0.2 mm). Rendering
  uses pybullet's EGL plugin (mesa llvmpipe, no GPU needed) when it loads,
  else TinyRenderer (whose half-pixel sampling offset is compensated);
  ``renderer=`` / env ``TRADEDCTL_RENDERER`` pick one.
  Depth is the z-buffer linearised to metres (distance along the optical
  axis, as a Kinect reports), NaN where nothing is seen or outside
  ``[near, far]``; optional Kinect noise (``CameraModel.add_noise``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pybullet as p

from tradedctl.geometry import invert, make_pose, pose_from_pq, pq_from_pose
from tradedctl.scene import baxter, workspace
from tradedctl.scene.camera import CameraModel
from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES, spec
from tradedctl.scene.scenes import place

#: Start pose of each arm [s0, s1, e0, e1, w0, w1, w2]: arms held out to the
#: sides, grippers down, out of the head camera's view of the placement
#: region (``baxter.named_pose("ready")``).
START_POSE = "ready"

#: Physics step (s) and solver iterations per step (30 holds grasps and stacks; 50 costs ~1.5x).
TIME_STEP = 1.0 / 240.0
SOLVER_ITERATIONS = 30
#: Motor force scale over the URDF effort (the arms carry no gravity
#: compensation in pybullet, Baxter's own controller does that).
FORCE_SCALE = 4.0
POSITION_GAIN = 0.3
VELOCITY_GAIN = 1.0
#: Gripper: opening of the l finger joint (r = minus it) when open / closed.
FINGER_OPEN = 0.020833
FINGER_CLOSED = 0.0
GRIPPER_FORCE = 20.0
GRIPPER_TIME = 0.6
#: Rendering z-buffer planes (the valid depth range is the camera's near/far).
RENDER_NEAR = 0.05
RENDER_FAR = 8.0
PARK_Z = -5.0
#: TinyRenderer's sampling offset (pixels), measured against the analytic table plane
#: (the EGL renderer needs none).
TINY_DU = float(os.environ.get("TRADEDCTL_TINY_DU", -0.5))
TINY_DV = float(os.environ.get("TRADEDCTL_TINY_DV", 0.5))
#: Default renderer: "auto" = pybullet's EGL plugin (mesa llvmpipe, ~5x faster than TinyRenderer
#: on this CPU) when it loads, else TinyRenderer. Env TRADEDCTL_RENDERER overrides.
RENDERER = os.environ.get("TRADEDCTL_RENDERER", "auto")
_EGL_CLIENTS = set()   # pybullet clients of this process that render with EGL
#: Default light direction of the renders, and the static bodies' colours (see set_appearance).
LIGHT_DIRECTION = (0.4, -0.3, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.55, 1)
TABLE_RGBA = (0.62, 0.47, 0.32, 1)
LEG_RGBA = (0.45, 0.33, 0.22, 1)


def start_joint_positions() -> dict:
    """Both arms' joint positions at :data:`START_POSE`."""
    return {n: q for arm in baxter.ARMS for n, q in
            zip(baxter.arm_joint_names(arm), baxter.named_pose(START_POSE, arm))}


@dataclass
class Frame:
    rgb: np.ndarray      # (H, W, 3) uint8
    depth: np.ndarray    # (H, W) float32 metres, NaN = no return
    seg: np.ndarray      # (H, W) int32 catalogue class id, 0 = other
    camera: CameraModel
    time: float


def projection_matrix(cam: CameraModel, near: float = RENDER_NEAR, far: float = RENDER_FAR,
                      dv: float = 0.0, du: float = 0.0) -> np.ndarray:
    """4x4 OpenGL projection reproducing the pinhole ``K`` (pixel (u, v) centre at integer u, v).

    ``du, dv`` shift the principal point (pixels) to undo a renderer's own
    sampling offset (TinyRenderer samples rows half a pixel off)."""
    W, H = cam.width, cam.height
    cx, cy = cam.cx + du, cam.cy + dv
    P = np.zeros((4, 4))
    P[0, 0] = 2 * cam.fx / W
    P[0, 2] = 1 - 2 * (cx + 0.5) / W
    P[1, 1] = 2 * cam.fy / H
    P[1, 2] = 2 * (cy + 0.5) / H - 1
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = -1
    return P


def view_matrix(T_world_camera: np.ndarray) -> np.ndarray:
    """4x4 OpenGL view (world -> GL camera: x right, y up, looking along -z) of an optical frame."""
    return np.diag([1.0, -1.0, -1.0, 1.0]) @ invert(T_world_camera)


def _gl(M):
    return [float(v) for v in np.asarray(M).T.reshape(-1)]  # column-major


class World:
    """Headless pybullet world; see the module docstring."""

    def __init__(self, seed: int = 0, noise: bool = False, gui: bool = False,
                 camera: CameraModel | None = None, time_step: float = TIME_STEP, renderer: str = RENDERER):
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.noise = noise
        self.camera = camera or CameraModel()
        self.time_step = time_step
        self.time = 0.0
        self.cid = p.connect(p.GUI if gui else p.DIRECT)
        self._p = dict(physicsClientId=self.cid)
        self.renderer = self._load_renderer(renderer)
        p.setGravity(0, 0, -9.81, **self._p)
        p.setTimeStep(time_step, **self._p)
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, enableConeFriction=0, **self._p)
        self.T_world_base = workspace.WORLD_T_BASE.copy()
        self.T_base_world = invert(self.T_world_base)
        self._shapes = {}
        self.bodies = {}           # name -> body id of the current scene
        self._class_of_body = {}   # body id -> class id
        self._grasps = {}          # arm -> (object name, constraint id)
        self._traj = None          # the active trajectory (see start_trajectory)
        self._traj_duration = 0.0
        self._gripper_cmd = {a: (False, 0.0) for a in baxter.ARMS}  # arm -> (closed, busy until)
        self.light_direction = list(LIGHT_DIRECTION)
        self.object_rgba = {}      # name -> rgba override (set_appearance); else the catalogue's
        self._build_static()
        self._build_robot()

    # ------------------------------------------------------------------ build
    def _load_renderer(self, which: str) -> str:
        """``egl`` (pybullet's EGL plugin, mesa llvmpipe on a CPU), ``tiny`` (TinyRenderer) or
        ``auto`` (EGL when it loads, else tiny). Must run before any body is created."""
        if which not in ("auto", "egl", "tiny"):
            raise ValueError(f"unknown renderer {which!r}; known: auto, egl, tiny")
        if which == "tiny":
            return "tiny"
        if _EGL_CLIENTS:
            # pybullet's EGL plugin shares one context per process: a second World closing it
            # would crash the first, so only one World per process renders with EGL
            if which == "egl":
                raise RuntimeError("the EGL renderer is in use by another World in this process")
            return "tiny"
        try:
            # Mesa's llvmpipe (loaded by the EGL plugin) and triton (imported by
            # torch._dynamo, e.g. via torchvision) carry clashing LLVMs: importing
            # triton after the plugin segfaults, before it is fine. So load it first.
            try:
                import triton  # noqa: F401
            except Exception:
                pass
            import pkgutil
            egl = pkgutil.get_loader("eglRenderer")
            if egl is None:
                raise RuntimeError("pybullet's eglRenderer plugin is not installed")
            if p.loadPlugin(egl.get_filename(), "_eglRendererPlugin", **self._p) < 0:
                raise RuntimeError("the EGL plugin did not load")
            _EGL_CLIENTS.add(self.cid)
            return "egl"
        except Exception:
            if which == "egl":
                raise
            return "tiny"

    def _build_static(self):
        # the floor: a 10 m x 10 m slab (a GEOM_PLANE without a visual crashes the EGL renderer)
        floor = p.createCollisionShape(p.GEOM_BOX, halfExtents=[5, 5, 0.05], **self._p)
        floor_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[5, 5, 0.05], rgbaColor=FLOOR_RGBA,
                                        **self._p)
        self.floor = p.createMultiBody(0, floor, floor_vis, basePosition=[0, 0, -0.05], **self._p)
        c = workspace.TABLE_CENTER
        s = workspace.TABLE_SIZE
        top_w = self.T_world_base @ np.r_[c, 1.0]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(s / 2), **self._p)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(s / 2), rgbaColor=TABLE_RGBA,
                                  **self._p)
        self.table = p.createMultiBody(0, col, vis, basePosition=list(top_w[:3]), **self._p)
        p.changeDynamics(self.table, -1, lateralFriction=0.8, **self._p)
        leg_h = top_w[2] - s[2] / 2
        leg_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.025, 0.025, leg_h / 2], **self._p)
        leg_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.025, 0.025, leg_h / 2],
                                      rgbaColor=LEG_RGBA, **self._p)
        self.legs = []
        for dx in (-1, 1):
            for dy in (-1, 1):
                pos = [top_w[0] + dx * (s[0] / 2 - 0.05), top_w[1] + dy * (s[1] / 2 - 0.05), leg_h / 2]
                self.legs.append(p.createMultiBody(0, leg_col, leg_vis, basePosition=pos, **self._p))

    def _build_robot(self):
        pos, quat = pq_from_pose(self.T_world_base)
        self.robot = p.loadURDF(str(baxter.urdf_path()), list(pos), list(quat), useFixedBase=True,
                                flags=p.URDF_USE_INERTIA_FROM_FILE, **self._p)
        self.joint_index = {}
        self.link_index = {}
        self.movable = []
        for i in range(p.getNumJoints(self.robot, **self._p)):
            ji = p.getJointInfo(self.robot, i, **self._p)
            name, jtype = ji[1].decode(), ji[2]
            self.link_index[ji[12].decode()] = i
            if jtype != p.JOINT_FIXED:
                self.joint_index[name] = i
                self.movable.append(name)
        self.arm_joints = baxter.arm_joint_names("right") + baxter.arm_joint_names("left")
        self.finger_joints = {a: baxter.GRIPPER_JOINTS[a] for a in baxter.ARMS}
        lims = baxter.joints()
        self.lower = {n: lims[n].lower for n in self.movable}
        self.upper = {n: lims[n].upper for n in self.movable}
        self.vmax = {n: lims[n].velocity for n in self.movable}
        self.effort = {n: lims[n].effort for n in self.movable}
        q0 = start_joint_positions()
        for arm in baxter.ARMS:
            l, r = self.finger_joints[arm]
            q0[l], q0[r] = FINGER_OPEN, -FINGER_OPEN
        self.set_joint_positions(q0)
        self.hold_all()

    def hold_all(self):
        """Motors of every movable joint hold their current positions."""
        self._hold(self.joint_positions())

    def _shape(self, name):
        if name not in self._shapes:
            sp = spec(name)
            mesh = str(sp.mesh_path)
            vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh, rgbaColor=list(sp.rgba), **self._p)
            if name == "cube":
                e = np.asarray(sp.extents) / 2
                col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(e),
                                             collisionFramePosition=[0, 0, e[2]], **self._p)
            elif name == "sphere":
                r = sp.extents[2] / 2
                col = p.createCollisionShape(p.GEOM_SPHERE, radius=r, collisionFramePosition=[0, 0, r],
                                             **self._p)
            else:
                f = sp.mesh_path.with_name(f"{name}_vhacd.obj") if sp.concave else sp.mesh_path
                col = p.createCollisionShape(p.GEOM_MESH, fileName=str(f), **self._p)
            self._shapes[name] = (col, vis)
        return self._shapes[name]

    # ------------------------------------------------------------------ scene
    def set_scene(self, names, seed: int = 0, settle: float = 0.25, **placement) -> dict:
        """Replace the objects by a seeded random placement of ``names``; returns {name: T_base_obj}.

        ``placement``: ``x_range``, ``y_range``, ``gap`` of ``scene.scenes.place``.
        ValueError (world unchanged) for unknown / repeated names or an unplaceable scene.
        """
        poses = place(names, seed, **placement)   # validates first: the world is untouched on error
        return self.set_object_poses(poses, settle=settle)

    def set_object_poses(self, poses: dict, settle: float = 0.25) -> dict:
        """Replace the objects by the given ones at ``{name: T_base_obj}`` and let them settle."""
        for n in poses:
            spec(n)
        self._release_all()
        for b in self.bodies.values():
            p.removeBody(b, **self._p)
        self.bodies, self._class_of_body = {}, {}
        for n, T in poses.items():
            col, vis = self._shape(n)
            Tw = self.T_world_base @ np.asarray(T, dtype=float)
            pos, quat = pq_from_pose(Tw)
            pos = pos + [0, 0, 0.001]
            b = p.createMultiBody(spec(n).mass, col, vis, basePosition=list(pos), baseOrientation=list(quat),
                                  **self._p)
            # resting objects may sleep (5x cheaper physics); grasped ones never do (see _try_grasp)
            p.changeDynamics(b, -1, lateralFriction=1.0, spinningFriction=0.001, rollingFriction=0.0005,
                             activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, **self._p)
            self.bodies[n] = b
            self._class_of_body[b] = spec(n).class_id
            if self.object_rgba:   # visual shapes are shared: colour every body of a painted world
                p.changeVisualShape(b, -1, rgbaColor=list(self.object_rgba.get(n, spec(n).rgba)), **self._p)
        if settle > 0:
            self.step(settle)
            for n, (v, w) in self.object_velocities().items():
                if np.linalg.norm(v) < 0.01 and np.linalg.norm(w) < 0.1:   # at rest: sleep until touched
                    p.changeDynamics(self.bodies[n], -1, activationState=p.ACTIVATION_STATE_SLEEP, **self._p)
        return self.object_poses()

    #: move_object refuses positions farther from the base (m): pybullet loses such bodies
    MAX_OBJECT_DISTANCE = 10.0

    def move_object(self, name: str, T_base_obj) -> np.ndarray:
        """Teleport one object of the scene to ``T_base_obj`` (at rest; for tests
        of loss and recovery: a kidnap, hiding it, taking it out of view).
        ValueError (world unchanged) for an unknown or held object or a bad pose."""
        if name not in self.bodies:
            raise ValueError(f"no object {name!r} in the scene; there are: {', '.join(self.bodies) or 'none'}")
        T = np.asarray(T_base_obj, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError("pose is not a finite 4x4 matrix")
        if np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max() > 1e-3 or np.linalg.det(T[:3, :3]) < 0:
            raise ValueError("pose rotation is not a rotation")
        if np.linalg.norm(T[:3, 3]) > self.MAX_OBJECT_DISTANCE:
            raise ValueError(f"position {np.round(T[:3, 3], 3).tolist()} is more than {self.MAX_OBJECT_DISTANCE:g} m "
                             f"from the base (the physics would lose it)")
        held = [a for a, g in self._grasps.items() if g and g[0] == name]
        if held:
            raise ValueError(f"{name} is held by the {held[0]} gripper")
        b = self.bodies[name]
        pos, quat = pq_from_pose(self.T_world_base @ T)
        p.resetBasePositionAndOrientation(b, list(pos), list(quat), **self._p)
        p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], **self._p)
        p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, **self._p)
        return self.object_poses()[name]

    def object_poses(self) -> dict:
        """Ground truth ``{name: T_base_obj}``."""
        out = {}
        for n, b in self.bodies.items():
            pos, quat = p.getBasePositionAndOrientation(b, **self._p)
            out[n] = self.T_base_world @ pose_from_pq(pos, quat)
        return out

    def object_velocities(self) -> dict:
        """``{name: (linear (3,), angular (3,))}`` in the base frame (per second)."""
        R = self.T_base_world[:3, :3]
        out = {}
        for n, b in self.bodies.items():
            v, w = p.getBaseVelocity(b, **self._p)
            out[n] = (R @ np.asarray(v), R @ np.asarray(w))
        return out

    def state(self) -> dict:
        """Everything a renderer needs: {"time", "joints": {name: q}, "objects": {name: T_base_obj}}."""
        return {"time": self.time, "joints": self.joint_positions(), "objects": self.object_poses()}

    def apply_state(self, state: dict):
        """Teleport to a ``state()`` (no physics): used by a render mirror in another process."""
        objs = state["objects"]
        if set(objs) != set(self.bodies):
            self.set_object_poses(objs, settle=0.0)
        for n, T in objs.items():
            pos, quat = pq_from_pose(self.T_world_base @ np.asarray(T))
            p.resetBasePositionAndOrientation(self.bodies[n], list(pos), list(quat), **self._p)
        for n, q in state["joints"].items():
            p.resetJointState(self.robot, self.joint_index[n], float(q), 0.0, **self._p)
        self.time = float(state["time"])

    def set_appearance(self, object_rgba: dict | None = None, table_rgba=None, floor_rgba=None,
                       leg_rgba=None, light_direction=None):
        """Per-render appearance (domain randomisation of the detector's training and test renders):
        object colours ``{name: rgba}`` (objects not named, and all with ``None``, get the
        catalogue's colour back; kept for later scenes until changed), the table / floor / leg
        colours and the light direction (``None``: the defaults). Geometry and physics are
        unchanged."""
        self.object_rgba = {n: tuple(map(float, c)) for n, c in (object_rgba or {}).items()}
        for n, b in self.bodies.items():
            p.changeVisualShape(b, -1, rgbaColor=list(self.object_rgba.get(n, spec(n).rgba)), **self._p)
        p.changeVisualShape(self.table, -1, rgbaColor=list(table_rgba or TABLE_RGBA), **self._p)
        p.changeVisualShape(self.floor, -1, rgbaColor=list(floor_rgba or FLOOR_RGBA), **self._p)
        for leg in self.legs:
            p.changeVisualShape(leg, -1, rgbaColor=list(leg_rgba or LEG_RGBA), **self._p)
        self.light_direction = list(light_direction if light_direction is not None else LIGHT_DIRECTION)

    # ------------------------------------------------------------------ camera
    def T_world_camera(self) -> np.ndarray:
        return self.T_world_base @ self.camera.T_base_camera

    def render(self, noise: bool | None = None, rgb_only_light: bool = False) -> Frame:
        """RGB-D + segmentation frame of the head camera at the current sim time."""
        cam = self.camera
        view = view_matrix(self.T_world_camera())
        proj = projection_matrix(cam, dv=TINY_DV if self.renderer == "tiny" else 0.0,
                                 du=TINY_DU if self.renderer == "tiny" else 0.0)
        _, _, rgba, zbuf, segbuf = p.getCameraImage(
            cam.width, cam.height, _gl(view), _gl(proj), renderer=p.ER_TINY_RENDERER, shadow=0,
            lightDirection=[float(v) for v in self.light_direction], flags=p.ER_NO_SEGMENTATION_MASK * 0, **self._p)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(cam.height, cam.width)
        segbuf = np.asarray(segbuf, dtype=np.int64).reshape(cam.height, cam.width)
        n, f = RENDER_NEAR, RENDER_FAR
        depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
        body = np.where(segbuf >= 0, segbuf & ((1 << 24) - 1), -1)
        depth[(body < 0) | ~(depth >= cam.near) | ~(depth <= cam.far)] = np.nan
        seg = np.zeros(body.shape, dtype=np.int32)
        for b, cid in self._class_of_body.items():
            seg[body == b] = cid
        if self.noise if noise is None else noise:
            depth = cam.add_noise(depth, self.rng)
            depth[~((depth >= cam.near) & (depth <= cam.far))] = np.nan
        return Frame(rgba[..., :3].copy(), depth, seg, cam, self.time)

    # ------------------------------------------------------------------ joints
    def joint_positions(self) -> dict:
        """``{joint name: position}`` of every movable joint."""
        idx = [self.joint_index[n] for n in self.movable]
        st = p.getJointStates(self.robot, idx, **self._p)
        return {n: s[0] for n, s in zip(self.movable, st)}

    def joint_velocities(self) -> dict:
        idx = [self.joint_index[n] for n in self.movable]
        st = p.getJointStates(self.robot, idx, **self._p)
        return {n: s[1] for n, s in zip(self.movable, st)}

    def _check_joints(self, names, values=None, tol=1e-6):
        unknown = [n for n in names if n not in self.joint_index]
        if unknown:
            raise ValueError(f"unknown joints {unknown}")
        if len(set(names)) != len(names):
            raise ValueError(f"repeated joint names in {list(names)}")
        if values is not None:
            v = np.asarray(values, dtype=float)
            if not np.all(np.isfinite(v)):
                raise ValueError("joint positions contain NaN or inf")
            lo = np.array([self.lower[n] for n in names]) - tol
            hi = np.array([self.upper[n] for n in names]) + tol
            bad = np.nonzero(np.any((v < lo) | (v > hi), axis=0) if v.ndim == 2 else ((v < lo) | (v > hi)))[0]
            if len(bad):
                raise ValueError("joint limits exceeded: " + ", ".join(
                    f"{names[i]} in [{lo[i] + tol:.4f}, {hi[i] - tol:.4f}]" for i in bad))

    def reset_robot(self, arm: str = "right"):
        """The robot back at its start: ``arm``'s gripper opened (what it held let go),
        both arms teleported to :data:`START_POSE` (a reused world between episodes)."""
        self.set_gripper(arm, closed=False)
        self.set_joint_positions(start_joint_positions())

    def set_joint_positions(self, q: dict):
        """Teleport joints (no physics); motors then hold the new positions. ValueError on bad input."""
        names = list(q)
        self._check_joints(names, [q[n] for n in names])
        for n in names:
            p.resetJointState(self.robot, self.joint_index[n], float(q[n]), 0.0, **self._p)
        self._hold({n: float(q[n]) for n in names})
        self._traj = None

    def _hold(self, targets: dict, velocities: dict | None = None):
        names = list(targets)
        idx = [self.joint_index[n] for n in names]
        forces = [self.effort[n] * (1.0 if n.startswith(("r_gripper", "l_gripper")) else FORCE_SCALE)
                  for n in names]
        kw = {}
        if velocities is not None:
            kw["targetVelocities"] = [velocities[n] for n in names]
        p.setJointMotorControlArray(self.robot, idx, p.POSITION_CONTROL, targetPositions=[targets[n] for n in names],
                                    forces=forces, positionGains=[POSITION_GAIN] * len(idx),
                                    velocityGains=[VELOCITY_GAIN] * len(idx), **kw, **self._p)

    def link_pose(self, link: str) -> np.ndarray:
        """``T_base_link`` of a robot link (URDF link frame), from the sim's own forward kinematics."""
        ls = p.getLinkState(self.robot, self.link_index[link], computeForwardKinematics=True, **self._p)
        return self.T_base_world @ pose_from_pq(ls[4], ls[5])

    def link_poses(self) -> dict:
        """``{link: T_base_link}`` of every robot link (the root ``base`` included)."""
        names = list(self.link_index)
        st = p.getLinkStates(self.robot, [self.link_index[n] for n in names], computeForwardKinematics=True,
                             **self._p)
        out = {"base": np.eye(4)}
        for n, s in zip(names, st):
            out[n] = self.T_base_world @ pose_from_pq(s[4], s[5])
        return out

    def tcp_pose(self, arm: str = "right") -> np.ndarray:
        """``T_base_tcp`` of an arm's tool centre point (``baxter.TCP_LINK``)."""
        return self.link_pose(baxter.TCP_LINK[arm])

    def inverse_kinematics(self, arm: str, T_base_tcp, iterations: int = 200) -> dict:
        """Arm joint positions putting the TCP at ``T_base_tcp`` (pybullet's damped IK, from the
        current state, within the joint limits). A convenience for tests and scripted demos; the
        planner has its own kinematics. Returns {joint: position}; check the result with
        ``tcp_pose`` after setting it."""
        pos, quat = pq_from_pose(self.T_world_base @ np.asarray(T_base_tcp, dtype=float))
        lo = [self.lower[n] for n in self.movable]
        hi = [self.upper[n] for n in self.movable]
        q = self.joint_positions()
        sol = p.calculateInverseKinematics(
            self.robot, self.link_index[baxter.TCP_LINK[arm]], list(pos), list(quat), lowerLimits=lo,
            upperLimits=hi, jointRanges=list(np.subtract(hi, lo)), restPoses=[q[n] for n in self.movable],
            maxNumIterations=iterations, residualThreshold=1e-6, **self._p)
        full = dict(zip(self.movable, sol))
        return {n: float(np.clip(full[n], self.lower[n], self.upper[n])) for n in baxter.arm_joint_names(arm)}

    # ------------------------------------------------------------------ trajectories
    def check_trajectory(self, joint_names, times, positions, speed_tolerance: float = 1.1):
        """Validate a trajectory; returns (names, times (N,), positions (N, J)); ValueError says why."""
        names = list(joint_names)
        if not names:
            raise ValueError("trajectory has no joint names")
        t = np.asarray(times, dtype=float).reshape(-1)
        Q = np.asarray(positions, dtype=float)
        if len(t) == 0:
            raise ValueError("trajectory has no points")
        if Q.ndim != 2 or Q.shape != (len(t), len(names)):
            raise ValueError(f"positions have shape {Q.shape}, expected ({len(t)}, {len(names)})")
        if not np.all(np.isfinite(t)):
            raise ValueError("time_from_start contains NaN or inf")
        if t[0] < 0 or np.any(np.diff(t) <= 0):
            raise ValueError("time_from_start must be non-negative and strictly increasing")
        self._check_joints(names, Q)
        q_now = self.joint_positions()
        q0 = np.array([q_now[n] for n in names])
        if t[0] == 0 and np.max(np.abs(Q[0] - q0)) > 0.05:
            j = int(np.argmax(np.abs(Q[0] - q0)))
            raise ValueError(f"first point at t=0 is {abs(Q[0, j] - q0[j]):.3f} rad away from the current "
                             f"{names[j]}; start at the current position or give it time")
        tt = np.r_[0.0, t] if t[0] > 0 else t
        QQ = np.vstack([q0, Q]) if t[0] > 0 else Q
        if len(tt) > 1:
            v = np.abs(np.diff(QQ, axis=0)) / np.diff(tt)[:, None]
            vmax = np.array([self.vmax[n] for n in names]) * speed_tolerance
            bad = np.nonzero(np.any(v > vmax, axis=0))[0]
            if len(bad):
                raise ValueError("velocity limits exceeded: " + ", ".join(
                    f"{names[i]} {v[:, i].max():.2f} > {vmax[i] / speed_tolerance:.2f} rad/s" for i in bad))
        return names, tt, QQ

    def start_trajectory(self, joint_names, times, positions):
        """Start following a trajectory (position control, sim time); ``step`` advances it.

        ValueError (and nothing changes) on unknown joints, NaN, limits exceeded.
        """
        names, t, Q = self.check_trajectory(joint_names, times, positions)
        self._traj = dict(names=names, t=t, Q=Q, t0=self.time)

    def trajectory_active(self) -> bool:
        return self._traj is not None

    def cancel_trajectory(self):
        self._traj = None

    def stop_joints(self, names):
        """Stop the trajectory: ``names`` hold where they are now (an arm stopped mid-motion)."""
        self._traj = None
        q = self.joint_positions()
        self._hold({n: q[n] for n in names if n in q})

    def execute_trajectory(self, joint_names, times, positions, settle: float = 0.2):
        """Follow a trajectory in sim time (blocking); returns (ok, message)."""
        try:
            self.start_trajectory(joint_names, times, positions)
        except ValueError as e:
            return False, str(e)
        names, Q = self._traj["names"], self._traj["Q"]
        while self._traj is not None:
            self.step(self.time_step)
        self.step(settle)
        q = self.joint_positions()
        err = max(abs(q[n] - Q[-1, i]) for i, n in enumerate(names))
        return True, f"executed {len(Q)} points over {self._traj_duration:.2f} s; final error {err:.4f} rad"

    def _advance_trajectory(self):
        tr = self._traj
        if tr is None:
            return
        t = self.time - tr["t0"]
        T, Q = tr["t"], tr["Q"]
        if t >= T[-1]:
            q = Q[-1]
            v = np.zeros(len(tr["names"]))
            self._traj_duration = float(T[-1])
            self._traj = None
        else:
            k = int(np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2))
            a = (t - T[k]) / (T[k + 1] - T[k])
            q = Q[k] + a * (Q[k + 1] - Q[k])
            v = (Q[k + 1] - Q[k]) / (T[k + 1] - T[k])
        self._hold(dict(zip(tr["names"], q)), dict(zip(tr["names"], v)))

    # ------------------------------------------------------------------ gripper
    def _finger_links(self, arm):
        pre = "r" if arm == "right" else "l"
        return {self.link_index[f"{pre}_gripper_{s}"] for s in ("l_finger", "r_finger", "l_finger_tip",
                                                                 "r_finger_tip")}

    def _touching(self, arm):
        """Name of the object touched by both fingers of ``arm`` (or None)."""
        pre = "r" if arm == "right" else "l"
        left = {self.link_index[f"{pre}_gripper_l_finger"], self.link_index[f"{pre}_gripper_l_finger_tip"]}
        right = {self.link_index[f"{pre}_gripper_r_finger"], self.link_index[f"{pre}_gripper_r_finger_tip"]}
        for n, b in self.bodies.items():
            links = {c[3] for c in p.getContactPoints(self.robot, b, **self._p)}
            if links & left and links & right:
                return n
        return None

    def start_gripper(self, arm: str, closed: bool):
        if arm not in baxter.ARMS:
            raise ValueError(f"unknown arm {arm!r}; known: {baxter.ARMS}")
        l, r = self.finger_joints[arm]
        target = FINGER_CLOSED if closed else FINGER_OPEN
        if not closed:
            self._release(arm)
        self._hold({l: target, r: -target})
        self._gripper_cmd[arm] = (bool(closed), self.time + GRIPPER_TIME)

    def gripper_busy(self, arm: str) -> bool:
        return self.time < self._gripper_cmd.get(arm, (False, 0.0))[1]

    def set_gripper(self, arm: str = "right", closed: bool = True):
        """Close (grasp what both fingers touch) or open (release) a gripper; returns (ok, message)."""
        try:
            self.start_gripper(arm, closed)
        except ValueError as e:
            return False, str(e)
        while self.gripper_busy(arm):
            self.step(self.time_step)
        if closed:
            held = self.held_object(arm)
            return True, f"{arm} gripper closed" + (f", holding {held}" if held else ", nothing grasped")
        return True, f"{arm} gripper open"

    def held_object(self, arm: str = "right"):
        g = self._grasps.get(arm)
        return g[0] if g else None

    def _try_grasp(self, arm):
        if arm in self._grasps:
            return
        n = self._touching(arm)
        if n is None:
            return
        link = self.link_index[f"{arm}_gripper_base_link"]
        ls = p.getLinkState(self.robot, link, computeForwardKinematics=True, **self._p)
        T_w_link = pose_from_pq(ls[0], ls[1])   # constraint frames are relative to the link's inertial frame
        pos, quat = p.getBasePositionAndOrientation(self.bodies[n], **self._p)
        T_link_obj = invert(T_w_link) @ pose_from_pq(pos, quat)
        pp, qq = pq_from_pose(T_link_obj)
        p.changeDynamics(self.bodies[n], -1, activationState=p.ACTIVATION_STATE_WAKE_UP, **self._p)
        p.changeDynamics(self.bodies[n], -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, **self._p)
        c = p.createConstraint(self.robot, link, self.bodies[n], -1, p.JOINT_FIXED, [0, 0, 0],
                               list(pp), [0, 0, 0], list(qq), [0, 0, 0, 1], **self._p)
        p.changeConstraint(c, maxForce=200, **self._p)
        self._grasps[arm] = (n, c)
        # the fingers stay where they touched: no fight between the motors and the constraint
        q = self.joint_positions()
        self._hold({j: q[j] for j in self.finger_joints[arm]})

    def _release(self, arm):
        g = self._grasps.pop(arm, None)
        if g:
            p.removeConstraint(g[1], **self._p)
            if g[0] in self.bodies:
                p.changeDynamics(self.bodies[g[0]], -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                                 **self._p)

    def _release_all(self):
        for arm in list(self._grasps):
            self._release(arm)

    # ------------------------------------------------------------------ time
    def step(self, seconds: float = TIME_STEP):
        """Advance physics by ``seconds`` (whole steps, at least one)."""
        n = max(1, int(round(seconds / self.time_step)))
        for _ in range(n):
            self._advance_trajectory()
            for arm, (closed, _) in self._gripper_cmd.items():
                if closed:
                    self._try_grasp(arm)
            p.stepSimulation(**self._p)
            self.time += self.time_step

    def close(self):
        if self.cid is not None and p.isConnected(self.cid):
            p.disconnect(self.cid)
        _EGL_CLIENTS.discard(self.cid)
        self.cid = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *a):
        self.close()


__all__ = ["World", "Frame", "projection_matrix", "view_matrix", "START_POSE", "start_joint_positions",
           "OBJECT_NAMES", "CATALOGUE"]
