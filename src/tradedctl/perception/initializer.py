"""Automatic tracker initialisation: one RGB-D frame -> the objects found
and their initial poses (paper, "Automated Object Tracker Initialization").

Mask R-CNN (``perception.detector``) gives a label and a mask per object;
the mask cuts the object's points out of the depth image (the mask is
eroded by one pixel so that mixed edge pixels do not drag the cloud toward
the background), ``registration.mask_pose`` gives the centroid baseline and
``registration.mesh_pose`` the CPD pose against the labelled mesh. When the
table's up axis is known (the camera pose), the names come from the detector's
scores *and* the objects' shapes in the depth image (``shape_labels``: top
height, extent, roundness against the catalogue), so that a repainted object
keeps its name; ``shape_labels=False`` keeps the detector's own labels. Poses are
``T_camera_object`` in the depth image's (optical) frame, as the trackers
expect. If the camera pose in the base frame is known (``CameraModel.
T_base_camera``, fixed on Baxter's head), the table's up axis seeds the
CPD's initial rotations.

Bad input raises ``ValueError`` with a message (wrong image sizes or
encodings, unknown names); an object that is not found is left out of
``found`` and its reason is put in ``missing``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import binary_erosion

from tradedctl.perception import registration, shape_labels
from tradedctl.scene.camera import CameraModel
from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES


@dataclass
class FoundObject:
    name: str
    score: float
    T_mesh: np.ndarray      # mesh_pose, 4x4 T_camera_object
    T_mask: np.ndarray      # mask_pose, 4x4 T_camera_object
    fit: float              # CPD fit (mean observed-to-model distance, m)
    n_points: int
    mask: np.ndarray = field(repr=False)
    #: how far the yaw can be trusted (deg, ``MeshPoseResult.yaw_spread``): 0 where the view fixes
    #: it (up to the object's symmetry), else the half-width of the yaws that explain the view
    yaw_spread: float = 0.0


def yaw_note(found) -> str:
    """'cup yaw +-35 deg' for the found objects whose yaw the view does not fix (a handle not
    seen), '' when the view fixes every yaw: said beside the poses wherever they are reported."""
    return ", ".join(f"{f.name} yaw +-{f.yaw_spread:.0f} deg" for f in found if f.yaw_spread > 0)


@dataclass
class InitResult:
    found: list                       # [FoundObject], best score first
    missing: dict                     # name -> why
    detect_s: float
    register_s: float
    cpu_s: float = float("nan")   # process CPU time of the call (the wall time on an idle core)

    @property
    def seconds(self) -> float:
        return self.detect_s + self.register_s

    def by_name(self) -> dict:
        return {f.name: f for f in self.found}


def check_names(names) -> list:
    """Requested names (empty -> all); ValueError names the unknown ones."""
    names = list(names or [])
    bad = [n for n in names if n not in CATALOGUE]
    if bad:
        raise ValueError(f"unknown object(s) {', '.join(map(repr, bad))}; known: {', '.join(OBJECT_NAMES)}")
    return names or list(OBJECT_NAMES)


class GroundTruthDetector:
    """Ground-truth 'detector' from a class-id segmentation (for evaluating
    registration alone and for tests): ``detect(rgb)`` needs ``seg`` set."""

    def __init__(self):
        self.seg = None

    def detect(self, rgb, depth=None):
        from tradedctl.perception.detector import Detection
        out = []
        for c in np.unique(self.seg):
            if 0 < c <= len(OBJECT_NAMES):
                m = self.seg == c
                ys, xs = np.nonzero(m)
                out.append(Detection(int(c), OBJECT_NAMES[c - 1], 1.0,
                                     np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float), m))
        return out


class ObjectInitializer:
    def __init__(self, detector, camera: CameraModel | None = None, use_up: bool = True,
                 min_points: int = 30, erode: int = 1, mesh_kwargs: dict | None = None,
                 shape_labels: bool = True):
        self.detector = detector
        self.shape_labels = bool(shape_labels)
        self.camera = camera or CameraModel()
        self.use_up = use_up
        self.min_points = int(min_points)
        self.erode = int(erode)
        self.mesh_kwargs = dict(mesh_kwargs or {})
        for n in OBJECT_NAMES:   # warm the model-point cache
            registration.model_points(n)

    def up_cam(self, camera: CameraModel):
        if not self.use_up or camera.T_base_camera is None:
            return None
        return np.asarray(camera.T_base_camera, float)[:3, :3].T @ np.array([0.0, 0.0, 1.0])

    def find(self, rgb, depth, names=None, camera: CameraModel | None = None) -> InitResult:
        cam = camera or self.camera
        wanted = check_names(names)
        rgb = np.asarray(rgb)
        depth = np.asarray(depth)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
            raise ValueError(f"depth must be (H, W) float metres, got {depth.shape} {depth.dtype}")
        if depth.shape != (cam.height, cam.width):
            raise ValueError(f"depth image is {depth.shape[1]}x{depth.shape[0]}, the camera is "
                             f"{cam.width}x{cam.height}")
        if rgb.shape[:2] != depth.shape:
            raise ValueError(f"rgb {rgb.shape[1]}x{rgb.shape[0]} and depth {depth.shape[1]}x{depth.shape[0]} "
                             "differ in size")
        t0 = time.perf_counter()
        c0 = time.process_time()
        up = self.up_cam(cam)
        if self.shape_labels and up is not None and hasattr(self.detector, "raw"):
            dets = shape_labels.label_by_shape(self.detector.raw(rgb, depth), depth, cam, up,
                                               self.detector.score_threshold,
                                               wanted=None if len(wanted) == len(OBJECT_NAMES) else wanted)
        else:
            dets = self.detector.detect(rgb, depth)
        t1 = time.perf_counter()
        found, missing = [], {}
        best = {}
        for d in dets:
            if d.name in wanted and d.name not in best:
                best[d.name] = d
        for name in wanted:
            d = best.get(name)
            if d is None:
                missing[name] = "not detected"
                continue
            m = d.mask
            if self.erode > 0:
                me = _erode(m, self.erode)
                if me.sum() >= self.min_points:
                    m = me
            pts = cam.backproject(depth, m)
            if pts.shape[0] < self.min_points:
                missing[name] = f"only {pts.shape[0]} depth points in its mask"
                continue
            try:
                T_mask = registration.mask_pose(pts)
                r = registration.mesh_pose(pts, name, up_cam=up, depth=depth, camera=cam, mask=d.mask,
                                           **self.mesh_kwargs)
            except ValueError as e:
                missing[name] = str(e)
                continue
            found.append(FoundObject(name, float(d.score), r.T, T_mask, float(r.fit), int(pts.shape[0]), d.mask,
                                     float(r.yaw_spread)))
        t2 = time.perf_counter()
        found.sort(key=lambda f: -f.score)
        return InitResult(found, missing, t1 - t0, t2 - t1, time.process_time() - c0)


def _erode(mask, iterations: int):
    """``binary_erosion(mask, iterations=iterations)`` on the mask's box
    (``shape_labels.on_mask_box``): the same mask, bit for bit, without eroding the whole image."""
    it = int(iterations)
    return shape_labels.on_mask_box(mask, it, lambda box: binary_erosion(box, iterations=it))


class ReinitPolicy:
    """When to try to find a lost object again (``~reinit_lost``): at most once
    per ``period`` s per object, the period doubling after each miss up to
    ``max_period`` (an object hidden or carried in the gripper is retried at a
    bounded rate, never flooded), back to ``period`` once it is found or no
    longer lost."""

    def __init__(self, period: float = 1.0, max_period: float = 8.0):
        self.period, self.max_period = float(period), float(max_period)
        self._next: dict = {}
        self._wait: dict = {}

    def due(self, key, now: float) -> bool:
        return now >= self._next.get(key, -np.inf)

    def tried(self, key, now: float, found: bool):
        w = self.period if found else min(self._wait.get(key, self.period / 2) * 2, self.max_period)
        self._wait[key] = w
        self._next[key] = now + w

    def recovered(self, key):
        self._next.pop(key, None)
        self._wait.pop(key, None)
