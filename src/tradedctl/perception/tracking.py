"""The multi-object tracker facade: one object the nodes and the experiments share.

``MultiObjectTracker(kind)`` wraps the particle or the Gaussian filter
(``kind = "particle" | "gaussian"``) with what a user of DBOT's services
needs: validated requests (names, meshes, poses), replacing or adding
objects, stopping, the camera (``downsampling_factor`` applied here), depth
frames checked and downsampled, and output velocities per second (DBOT's are
per filter step). Poses are ``T_cam_obj`` in the depth image's optical frame.

Every frame is validated first (:mod:`frame_check`: range, valid pixels,
implausible jumps); a rejected frame raises :class:`FrameRejected` and
changes no filter state (nor does a frame the filter itself cannot digest:
the filters commit a frame all at once). Initial poses outside the camera's
view or range are refused.

**Health.** After each frame every object gets a confidence (the share of
its expected footprint that the depth supports, ``MultiObjectFilter.support``),
the seconds it has been unsupported (confidence below
``track_status/support_threshold``) and ``lost``: unsupported for more than
``lost_after`` s, or with no support at all (below ``empty_threshold``) for
``lost_after_empty`` s (a fallen, moved or hidden object; both past the
``converge_time`` grace of a (re)started object, except that an object
the depth has already supported since its (re)start falls under the
no-support rule within the grace too). A lost object is *held*
at its last supported pose (the start-up search's pose if it never was
supported): the filter stops updating it, so it never
runs off with the noise, and it is published there, flagged, until
``resume_frames`` frames in a row support the held pose again
(``resume_threshold``; it is then restarted there) or it is replaced.

Frames come from a small provider, as dbot_ros feeds one tracker from a live
camera or a recorded set: the ROS node (``ros/tracker_node.py``) hands it
``sensor_msgs/Image`` frames, the experiments a :class:`SimFrames` source.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from tradedctl.geometry import invert
from tradedctl.params import dataclass_from
from tradedctl.perception.filter_base import FilterError
from tradedctl.perception.frame_check import FrameCheckParams, FrameRejected, FrameValidator, pose_in_view
from tradedctl.perception.gaussian_filter import GaussianFilter, GaussianFilterParams
from tradedctl.perception.particle_filter import ParticleFilter, ParticleFilterParams
from tradedctl.perception.render import MeshModel, PixelGrid, downsample_depth
from tradedctl.perception.startup import StartupParams
from tradedctl.scene.camera import CameraModel

__all__ = ["TRACKER_KINDS", "TrackRequest", "TrackedState", "MultiObjectTracker", "load_model",
           "validate_pose", "SimFrames", "default_params", "FrameRejected", "StatusParams"]

TRACKER_KINDS = ("particle", "gaussian")
#: Nominal frame period (DBOT's models are discretised for 30 fps).
FRAME_PERIOD = 1.0 / 30.0


@lru_cache(maxsize=32)
def _model_cached(path: str, mtime: float, max_triangles: int) -> MeshModel:
    import trimesh
    mesh = trimesh.load(path, force="mesh", process=False)
    return MeshModel(mesh, max_triangles=max_triangles)


def load_model(mesh_path, max_triangles: int = 3000) -> MeshModel:
    """The ray-casting model of a mesh file (cached per file); ValueError when
    the file is missing or has no triangles."""
    p = Path(mesh_path)
    if not p.is_file():
        raise ValueError(f"mesh {p} does not exist")
    try:
        return _model_cached(str(p.resolve()), p.stat().st_mtime, int(max_triangles))
    except Exception as e:  # trimesh / open3d errors
        raise ValueError(f"mesh {p} cannot be loaded: {e}") from None


def validate_pose(T) -> np.ndarray:
    """A finite rigid 4x4 pose, or ValueError saying why."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("pose is not a finite 4x4 matrix")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-3 or np.linalg.det(R) < 0:
        raise ValueError("pose rotation is not a rotation")
    return T


@dataclass
class TrackRequest:
    name: str
    mesh_path: Path
    T_cam_obj: np.ndarray
    ori: tuple = ("", "", "")     # (package, directory, name) as asked, echoed in the output


@dataclass
class TrackedState:
    name: str
    T_cam_obj: np.ndarray
    linear: np.ndarray            # m/s, camera frame (velocity of the mesh origin)
    angular: np.ndarray           # rad/s, camera frame
    ori: tuple = ("", "", "")
    confidence: float = 1.0       # 0..1: share of the expected footprint the depth supports
    lost: bool = False            # held at its last supported pose
    seconds_unsupported: float = 0.0


@dataclass
class StatusParams:
    """``track_status/*``: when an object counts as unsupported and lost."""
    support_threshold: float = 0.3
    lost_after: float = 0.5
    #: confidence below this is no support at all (a fallen, moved or fully hidden object) ...
    empty_threshold: float = 0.05
    #: ... and is lost after this many seconds, not lost_after
    lost_after_empty: float = 0.2
    converge_time: float = 1.5
    resume_threshold: float = 0.5
    resume_frames: int = 3

    @classmethod
    def from_params(cls, p: dict | None) -> "StatusParams":
        return dataclass_from(cls, p)


@dataclass
class _Health:
    T_supported: np.ndarray       # last supported pose (mesh frame, camera)
    start: float | None = None    # time of the first frame after the (re)start
    last_supported: float | None = None
    last_some: float | None = None  # last time the confidence was at least empty_threshold
    lost: bool = False
    resume: int = 0
    confidence: float = 0.0
    seconds_unsupported: float = 0.0
    #: the depth has supported it (confidence >= support_threshold) since the (re)start
    located: bool = False

    def unsupported_for(self, time):
        return 0.0 if self.last_supported is None else max(0.0, time - self.last_supported)

    def overdue(self, time, sp: "StatusParams") -> bool:
        """The lost rule at ``time`` (module doc): past the ``converge_time`` grace of the
        (re)start, unsupported for more than ``lost_after`` s or with no support at all for
        more than ``lost_after_empty`` s. Within the grace, an object the depth has
        already supported since the (re)start (located: it needs no time to converge)
        is lost by the no-support rule (a re-found object that falls, is dropped or
        carried off at once)."""
        if self.start is None:
            return False
        empty = 0.0 if self.last_some is None else max(0.0, time - self.last_some)
        if time - self.start <= sp.converge_time:
            return self.located and empty > sp.lost_after_empty
        return self.unsupported_for(time) > sp.lost_after or empty > sp.lost_after_empty


def default_params(kind: str) -> dict:
    """The yaml defaults of ``config/<kind>_tracker.yaml`` (the namespace
    ``particle_filter`` / ``gaussian_filter`` plus the top-level keys)."""
    import yaml
    from tradedctl import PACKAGE_ROOT
    with open(PACKAGE_ROOT / "config" / f"{kind}_tracker.yaml") as f:
        return yaml.safe_load(f)


class MultiObjectTracker:
    """Thread-safe: requests (track/add/stop) and frames may come from
    different threads; a request never leaves the tracker half-changed."""

    def __init__(self, kind: str = "particle", params: dict | None = None, camera: CameraModel | None = None,
                 downsampling_factor: int | None = None, nthreads: int = 1, seed: int = 0):
        if kind not in TRACKER_KINDS:
            raise ValueError(f"unknown tracker kind {kind!r}; known: {TRACKER_KINDS}")
        self.kind = kind
        cfg = params if params is not None else default_params(kind)
        from tradedctl.params import check_dbot_unsupported
        check_dbot_unsupported(cfg, f"{kind} tracker")      # use_gpu etc.: only DBOT's defaults
        self.cfg = cfg
        ns = cfg.get(f"{kind}_filter", {}) or {}
        self.fparams = (ParticleFilterParams.from_params(ns) if kind == "particle"
                        else GaussianFilterParams.from_params(ns))
        self.factor = int(downsampling_factor or cfg.get("downsampling_factor", 4))
        self.max_triangles = int(cfg.get("max_triangles", 3000))
        self.nthreads = int(nthreads)
        self.seed = int(seed)
        self.lock = threading.RLock()
        self.camera: CameraModel | None = None
        self.filter = None
        self.requests: list[TrackRequest] = []
        self.last_time: float | None = None
        self.frames = 0
        self.rejected = 0
        self.frame_check = FrameCheckParams.from_params(cfg.get("frame_check"))
        self.validator = FrameValidator(self.frame_check)
        self.status_params = StatusParams.from_params(cfg.get("track_status"))
        self.health: dict[str, _Health] = {}
        if camera is not None:
            self.set_camera(camera)

    # -- camera ------------------------------------------------------------
    def set_camera(self, camera: CameraModel):
        """Set (or change) the camera; the objects keep their estimates.
        ValueError (nothing changes) for a camera without valid intrinsics."""
        with self.lock:
            if not (np.isfinite(camera.K).all() and camera.fx > 0 and camera.fy > 0):
                raise ValueError(f"camera intrinsics are not finite and positive: K = {camera.K.tolist()}")
            if camera.width // self.factor < 1 or camera.height // self.factor < 1:
                raise ValueError(f"camera {camera.width}x{camera.height} is smaller than the downsampling factor")
            same = (self.camera is not None and self.camera.width == camera.width and
                    self.camera.height == camera.height and np.allclose(self.camera.K, camera.K))
            if same:
                return
            current = self._current_requests()
            self.camera = camera
            grid = PixelGrid(camera, self.factor)
            cls = ParticleFilter if self.kind == "particle" else GaussianFilter
            self.filter = cls(grid, self.fparams, nthreads=self.nthreads, seed=self.seed)
            sp = self.cfg.get("track_status", {}) or {}
            for k in ("min_observed_share", "max_occluded_share", "occluded_margin", "min_support_to_move", "support_tolerance",
                      "support_sigma_factor", "min_informative_share", "support_noise_factor", "noise_every"):
                if k in sp:
                    setattr(self.filter, k, int(sp[k]) if k == "noise_every" else float(sp[k]))
            self.filter.startup = StartupParams.from_params(self.cfg.get("initial_search"))
            self.validator.reset()
            if current:
                self._start(current)

    @property
    def has_camera(self) -> bool:
        return self.filter is not None

    # -- requests ----------------------------------------------------------
    def _check(self, requests) -> list[tuple[TrackRequest, MeshModel]]:
        if not requests:
            raise ValueError("no objects given")
        names = [r.name for r in requests]
        if any(not n for n in names):
            raise ValueError("empty object name")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate object names: {', '.join(dup)}")
        out = []
        for r in requests:
            T = validate_pose(r.T_cam_obj)
            if T[2, 3] <= 0:
                raise ValueError(f"{r.name}: initial pose is behind the camera (z = {T[2, 3]:.3f})")
            m = load_model(r.mesh_path, self.max_triangles)
            if self.camera is not None:
                why = pose_in_view(self.camera, T, m.radius, self.frame_check.near, self.frame_check.far, m.offset)
                if why:
                    raise ValueError(f"{r.name}: initial {why}")
            out.append((TrackRequest(r.name, Path(r.mesh_path), T, r.ori), m))
        return out

    def _current_requests(self) -> list[TrackRequest]:
        if self.filter is None:
            return list(self.requests)
        est = {e.name: e.T_cam_obj for e in self.filter.estimates()}
        return [TrackRequest(r.name, r.mesh_path, est.get(r.name, r.T_cam_obj), r.ori) for r in self.requests]

    def _start(self, requests):
        checked = self._check(requests)
        if self.filter is not None:
            self.filter.set_objects([r.name for r, _ in checked], [m for _, m in checked],
                                    [r.T_cam_obj for r, _ in checked])
        self.requests = [r for r, _ in checked]

    def track(self, requests: list[TrackRequest]):
        """Replace whatever was tracked by these objects (all validated first;
        on ValueError nothing changes). Without a camera yet, tracking starts
        with the first camera."""
        with self.lock:
            checked = self._check(requests)
            if self.filter is not None:
                self.filter.set_objects([r.name for r, _ in checked], [m for _, m in checked],
                                        [r.T_cam_obj for r, _ in checked])
            self.requests = [r for r, _ in checked]
            self.health = {r.name: _Health(np.array(r.T_cam_obj)) for r, _ in checked}
            self.last_time = None

    def add(self, request: TrackRequest):
        """Add one object, or replace the one of that name."""
        with self.lock:
            (r, m), = self._check([request])
            if self.filter is not None:
                self.filter.add_object(r.name, m, r.T_cam_obj)
            self.requests = [q for q in self.requests if q.name != r.name] + [r]
            self.health[r.name] = _Health(np.array(r.T_cam_obj))

    def stop(self):
        with self.lock:
            if self.filter is not None:
                self.filter.remove_all()
            self.requests = []
            self.health = {}
            self.last_time = None

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.requests]

    # -- frames ------------------------------------------------------------
    def check_depth(self, depth) -> np.ndarray:
        """The validated, downsampled depth (flat) of a full-size frame, or
        FrameRejected (a ValueError); changes nothing (see :meth:`update`)."""
        return self._peek(depth)[0]

    def _peek(self, depth):
        if self.camera is None:
            raise FrameRejected("no camera_info yet")
        d = np.asarray(depth)
        if d.shape != (self.camera.height, self.camera.width):
            raise FrameRejected(f"depth image is {d.shape[1] if d.ndim > 1 else d.size}x{d.shape[0]}, "
                                f"camera_info says {self.camera.width}x{self.camera.height}")
        ds = downsample_depth(d, self.factor)
        ds, st = self.validator.peek(ds)
        return ds.reshape(-1), st

    def update(self, depth, time: float) -> list[TrackedState]:
        """One frame (full-size depth, metres, NaN/0 = no return) at ``time``
        seconds; returns every object's state. FrameRejected (a ValueError)
        for a bad frame: no filter state changes then (:meth:`rejected_states`
        gives the status to report for it)."""
        with self.lock:
            try:
                ds, st = self._peek(depth)
                if not self.requests:
                    self.validator.commit(st)
                    return []
                self.filter.update(ds, time)
            except FilterError as e:
                e = FrameRejected(f"the filter could not use the frame: {e}")
                self.validator.note_rejection(e)
                self.rejected += 1
                raise e from None
            except FrameRejected as e:
                self.validator.note_rejection(e)
                self.rejected += 1
                raise
            self.validator.commit(st)
            dt = FRAME_PERIOD
            if self.last_time is not None and 0.0 < time - self.last_time < 1.0:
                dt = time - self.last_time
            self.last_time = time
            self.frames += 1
            est = self._judge(ds, time)
            return self._states(dt, est)

    def _judge(self, ds, time):
        """Confidence, unsupported time and lost/hold for every object after a
        frame; returns the estimates after it."""
        sp = self.status_params
        support = self.filter.support(ds)
        est = self.filter.estimates()
        changed = False
        for i, name in enumerate(self.filter.names):
            h = self.health.setdefault(name, _Health(est[i].T_cam_obj.copy()))
            conf = support[i][0]
            h.confidence = conf
            if h.start is None:
                # the first frame of a (re)started object: its pose is now the start-up
                # search's (never worse by its score than the one asked for), which is
                # the pose to hold it at if it is lost before the depth ever supports it
                h.start = h.last_supported = h.last_some = time
                h.T_supported = est[i].T_cam_obj.copy()
            if conf >= sp.empty_threshold or h.last_some is None:
                h.last_some = time
            if h.lost:
                h.resume = h.resume + 1 if conf >= sp.resume_threshold else 0
                if h.resume >= sp.resume_frames:
                    self.filter.release(i)
                    changed = True
                    h.lost, h.resume, h.start, h.last_supported, h.last_some = False, 0, time, time, time
                    h.located = True
                    h.T_supported = self.filter.estimates()[i].T_cam_obj.copy()
            elif conf >= sp.support_threshold:
                h.last_supported = time
                h.located = True
                h.T_supported = est[i].T_cam_obj.copy()
            elif h.overdue(time, sp):
                h.lost, h.resume = True, 0
                self.filter.hold(i, h.T_supported)
                changed = True
            h.seconds_unsupported = 0.0 if conf >= sp.support_threshold else h.unsupported_for(time)
        return self.filter.estimates() if changed else est

    def _states(self, dt=None, est=None) -> list[TrackedState]:
        ori = {r.name: r.ori for r in self.requests}
        out = []
        for e in (self.filter.estimates() if est is None else est):
            h = self.health.get(e.name)
            lin, ang = (e.linear / dt, e.angular / dt) if dt else (np.zeros(3), np.zeros(3))
            if h is not None and h.lost:
                lin, ang = np.zeros(3), np.zeros(3)
            out.append(TrackedState(e.name, e.T_cam_obj, lin, ang, ori.get(e.name, ("", "", "")),
                                    h.confidence if h else 0.0, bool(h.lost) if h else False,
                                    h.seconds_unsupported if h else 0.0))
        return out

    def rejected_states(self, time: float) -> list[TrackedState]:
        """The status to report for a rejected frame at ``time``: the poses as
        they are, confidence 0 (that frame supports nothing), the unsupported
        time counted on, lost as the rule would say. Changes nothing."""
        with self.lock:
            if self.filter is None:
                return []
            sp = self.status_params
            out = []
            for s in self._states():
                h = self.health.get(s.name)
                secs = h.unsupported_for(time) if h else 0.0
                lost = bool(h and (h.lost or h.overdue(time, sp)))
                out.append(TrackedState(s.name, s.T_cam_obj, s.linear, s.angular, s.ori, 0.0, lost, secs))
            return out

    def states(self) -> list[TrackedState]:
        with self.lock:
            if self.filter is None:
                return [TrackedState(r.name, r.T_cam_obj, np.zeros(3), np.zeros(3), r.ori) for r in self.requests]
            return self._states()


@dataclass
class SimFrames:
    """Depth frames of the simulated world, in-process (the experiments' provider).

    For a static scene, ``static=True`` renders the clean depth once and
    draws fresh Kinect noise for each frame (the same noise model the World
    applies), which is what re-rendering a static scene gives, 30x faster.
    ``before_frame(world, k)`` may move the robot or objects between frames.
    """
    world: object
    rate: float = 30.0
    noise: bool = True
    static: bool = False
    before_frame: object = None
    seed: int = 0
    _clean: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        self.rng = np.random.default_rng(self.seed)
        #: the last rendered Frame (not for static scenes)
        self.last = None

    @property
    def camera(self) -> CameraModel:
        return self.world.camera

    def ground_truth(self) -> dict:
        """{name: T_cam_obj} now."""
        T_cb = invert(self.world.camera.T_base_camera)
        return {n: T_cb @ T for n, T in self.world.object_poses().items()}

    def frames(self, n: int):
        """Yield (k, time, depth) for n frames."""
        for k in range(n):
            if self.before_frame is not None:
                self.before_frame(self.world, k)
            t = k / self.rate
            if self.static:
                if self._clean is None:
                    self._clean = self.world.render(noise=False).depth
                d = self._clean
                if self.noise:
                    d = self.camera.add_noise(d, self.rng)
                    cam = self.camera
                    d[~((d >= cam.near) & (d <= cam.far))] = np.nan
            else:
                self.last = self.world.render(noise=self.noise)
                d = self.last.depth
            yield k, t, d
