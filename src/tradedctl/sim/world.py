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
* Grasp: ``sim.gripper`` (closing on an object both fingers touch adds a
  fixed constraint, so it follows the hand; opening removes it).
* Camera: ``sim.gl_camera`` (pybullet's EGL or TinyRenderer, view and
  projection from ``scene.camera.CameraModel``, metric depth, optional noise).
* Trajectories: ``sim.trajectory`` validates them and gives the set point
  (pure numpy); this class feeds the set points to the motors each step.

The modules of ``sim/``: ``world`` (this: the scene, the robot, the objects,
physics time), ``gl_camera``, ``trajectory``, ``gripper``, ``raycast`` (the
ray-cast depth camera), ``renderer`` (rendering in a second process) and
``scheduler`` (the sim node's loop timing and command queue).
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from tradedctl.geometry import invert, make_pose, pose_from_pq, pq_from_pose
from tradedctl.scene import baxter, workspace
from tradedctl.scene.camera import CameraModel
from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES, spec
from tradedctl.scene.scenes import place
from tradedctl.sim import gl_camera
from tradedctl.sim.gl_camera import (RENDER_FAR, RENDER_NEAR, RENDERER, TINY_DU, TINY_DV, Frame,  # noqa: F401
                                     projection_matrix, view_matrix)
from tradedctl.sim.gripper import FINGER_CLOSED, FINGER_OPEN, GRIPPER_FORCE, GRIPPER_TIME, Grippers  # noqa: F401
from tradedctl.sim.trajectory import JointLimits, TrajectoryFollower, check_joint_values
from tradedctl.sim.trajectory import check_trajectory as _check_trajectory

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
PARK_Z = -5.0
#: Default light direction of the renders, and the static bodies' colours (see set_appearance).
LIGHT_DIRECTION = (0.4, -0.3, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.55, 1)
TABLE_RGBA = (0.62, 0.47, 0.32, 1)
LEG_RGBA = (0.45, 0.33, 0.22, 1)


def start_joint_positions() -> dict:
    """Both arms' joint positions at :data:`START_POSE`."""
    return {n: q for arm in baxter.ARMS for n, q in
            zip(baxter.arm_joint_names(arm), baxter.named_pose(START_POSE, arm))}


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
        self.grippers = Grippers(self)
        self._traj = None          # the active TrajectoryFollower (see start_trajectory)
        self._traj_duration = 0.0
        self.light_direction = list(LIGHT_DIRECTION)
        self.object_rgba = {}      # name -> rgba override (set_appearance); else the catalogue's
        self._build_static()
        self._build_robot()

    # ------------------------------------------------------------------ build
    def _load_renderer(self, which: str) -> str:
        return gl_camera.load_renderer(self.cid, which)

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
        self.limits = JointLimits(self.lower, self.upper, self.vmax)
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
        self.grippers.release_all()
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
            # resting objects may sleep (5x cheaper physics); grasped ones never do (sim.gripper)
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
        held = self.grippers.holder(name)
        if held:
            raise ValueError(f"{name} is held by the {held} gripper")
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
        return gl_camera.render(self.cid, self.renderer, self.camera, self.T_world_camera(), self._class_of_body,
                                self.light_direction, self.noise if noise is None else noise, self.rng, self.time)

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
        check_joint_values(names, self.limits, values, tol)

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
        current state, within the joint limits). Returns {joint: position}; check the result with
        ``tcp_pose`` after setting it.

        Why a second IK beside the planner's (``planning.kinematics.solve_ik_batch``): this one
        is the simulator's own, computed by pybullet on the bodies it simulates, with no
        collision model, no grasp candidates and no seeds. Tests and scripted set-ups (moving
        an arm into the camera's view, occluding an object) use it to place the arm in the
        sim independently of the planner, so that the planner's kinematics are checked against
        the simulator (``test_planning_kinematics``) and never against themselves."""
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
        """Validate a trajectory (``sim.trajectory.check_trajectory`` against this robot's
        joints, limits and current position); returns (names, times (N,), positions (N, J));
        ValueError says why."""
        return _check_trajectory(joint_names, times, positions, self.joint_positions(), self.limits, speed_tolerance)

    def start_trajectory(self, joint_names, times, positions):
        """Start following a trajectory (position control, sim time); ``step`` advances it.

        ValueError (and nothing changes) on unknown joints, NaN, limits exceeded.
        """
        names, t, Q = self.check_trajectory(joint_names, times, positions)
        self._traj = TrajectoryFollower(names, t, Q, self.time)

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
        names, Q = self._traj.names, self._traj.Q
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
        q, v, finished = tr.setpoint(self.time)
        if finished:
            self._traj_duration = tr.duration
            self._traj = None
        self._hold(dict(zip(tr.names, q)), dict(zip(tr.names, v)))

    # ------------------------------------------------------------------ gripper (sim.gripper)
    def start_gripper(self, arm: str, closed: bool):
        self.grippers.start(arm, closed)

    def gripper_busy(self, arm: str) -> bool:
        return self.grippers.busy(arm)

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
        return self.grippers.held(arm)

    def gripper_state(self, arm: str = "right") -> dict:
        """``sim.gripper.Grippers.state``: closed, moving, held, position (%)."""
        return self.grippers.state(arm)

    # ------------------------------------------------------------------ time
    def step(self, seconds: float = TIME_STEP):
        """Advance physics by ``seconds`` (whole steps, at least one)."""
        n = max(1, int(round(seconds / self.time_step)))
        for _ in range(n):
            self._advance_trajectory()
            self.grippers.step()
            p.stepSimulation(**self._p)
            self.time += self.time_step

    def close(self):
        if self.cid is not None and p.isConnected(self.cid):
            p.disconnect(self.cid)
        gl_camera.release_renderer(self.cid)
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
