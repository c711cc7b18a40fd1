"""What the two multi-object trackers share: objects, their mutual occlusion,
and the estimate they report.

Both filters treat each object as one block of the state (DBOT's coordinate
sampling, one block per object part) and update the blocks in turn within a
frame. While block k is updated, the other objects are represented by the
depth of their current mean pose (blocks updated earlier in the frame already
at their new estimate), so each object's predicted depth at a pixel is
``min(own render, others' depth)``: an object in front of another takes the
pixels it covers away from it. Pixels seen by the other objects contribute
the same to every hypothesis of block k, so they are left out of its
likelihood (they cannot change its weights).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.perception.render import DepthRenderer, MeshModel, PixelGrid

__all__ = ["ObjectEstimate", "MultiObjectFilter"]


@dataclass
class ObjectEstimate:
    """One object's estimate: ``T_cam_obj`` (mesh frame in the camera frame)
    and its velocity in the camera frame, per filter step (``linear`` m,
    ``angular`` rad); the tracker facade turns it into per second."""
    name: str
    T_cam_obj: np.ndarray
    linear: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular: np.ndarray = field(default_factory=lambda: np.zeros(3))


class MultiObjectFilter:
    """Base of the particle and Gaussian filters (one block per object)."""

    def __init__(self, grid: PixelGrid, nthreads: int = 1, seed: int = 0):
        self.grid = grid
        self.renderer = DepthRenderer(grid, nthreads)
        self.rng = np.random.default_rng(seed)
        self.names: list[str] = []
        self.models: list[MeshModel] = []
        self._mean_depth: list[np.ndarray] = []      # per object (H*W,) depth at its mean

    # -- objects -------------------------------------------------------------
    def _index(self, name: str) -> int | None:
        return self.names.index(name) if name in self.names else None

    def set_objects(self, names, models, T_cam_objs):
        """Replace every tracked object."""
        if not (len(names) == len(models) == len(T_cam_objs)):
            raise ValueError("names, models and poses differ in length")
        self.names, self.models, self._mean_depth = [], [], []
        self._reset()
        for n, m, T in zip(names, models, T_cam_objs):
            self.add_object(n, m, T)

    def add_object(self, name, model: MeshModel, T_cam_obj):
        """Add one object, or replace the one of that name."""
        T_cam_center = np.asarray(T_cam_obj, dtype=float) @ model.T_obj_center()
        i = self._index(name)
        if i is None:
            self.names.append(name)
            self.models.append(model)
            self._mean_depth.append(np.full(self.grid.size, np.inf, dtype=np.float32))
            i = len(self.names) - 1
            self._init_block(i, T_cam_center, new=True)
        else:
            self.models[i] = model
            self._init_block(i, T_cam_center, new=False)
        self._refresh_mean_depth(i)

    def remove_all(self):
        self.set_objects([], [], [])

    # -- occlusion between objects ------------------------------------------
    def _refresh_mean_depth(self, i):
        T = self.mean_center_pose(i)
        m = self.models[i]
        d = np.full(self.grid.size, np.inf, dtype=np.float32)
        pix = self.grid.roi(T[:3, 3], m.radius)
        if len(pix):
            d[pix] = self.renderer.render(m, T[None, :3, :3], T[None, :3, 3], pix)[0]
        self._mean_depth[i] = d

    def _others_depth(self, i, pixels) -> np.ndarray:
        out = np.full(len(pixels), np.inf, dtype=np.float32)
        for j, d in enumerate(self._mean_depth):
            if j != i:
                np.minimum(out, d[pixels], out=out)
        return out

    # -- the frame -----------------------------------------------------------
    def update(self, depth_flat: np.ndarray, time: float):
        """One filter step on a downsampled depth image (H*W,), NaN = no return."""
        depth_flat = np.asarray(depth_flat, dtype=np.float32).reshape(-1)
        if depth_flat.size != self.grid.size:
            raise ValueError(f"depth has {depth_flat.size} pixels, the filter's grid {self.grid.size}")
        for i in range(len(self.names)):
            self._update_block(i, depth_flat, float(time))
            self._refresh_mean_depth(i)

    def estimates(self) -> list[ObjectEstimate]:
        out = []
        for i, n in enumerate(self.names):
            T = self.mean_center_pose(i) @ self.models[i].T_center_obj()
            lin, ang = self.mean_velocity(i)
            Rc = self.mean_center_pose(i)[:3, :3]
            w = Rc @ ang
            # velocity of the mesh origin, not of the centred frame
            v = Rc @ lin + np.cross(w, Rc @ (-self.models[i].offset))
            out.append(ObjectEstimate(n, T, v, w))
        return out

    # -- for subclasses ------------------------------------------------------
    def _reset(self):
        raise NotImplementedError

    def _init_block(self, i, T_cam_center, new: bool):
        raise NotImplementedError

    def _update_block(self, i, depth_flat, time):
        raise NotImplementedError

    def mean_center_pose(self, i) -> np.ndarray:
        raise NotImplementedError

    def mean_velocity(self, i):
        """(linear (3,), angular (3,)) in the object's frame, per step."""
        raise NotImplementedError
