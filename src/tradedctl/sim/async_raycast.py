"""Ray-cast depth in child processes, so that physics, /clock and the topics go on
while a frame is cast (the sim node's ``raycast_processes: n``; the default 0 casts in
the sim loop, which measured as well or better on this shared 2-core machine).

Why: the whole ``teleop.launch`` on two cores ran at a real-time factor of ~0.83-0.88,
and the sim's own loop was the bottleneck while the arm moved: in the episode a
640x480 frame then costs 30-50 ms of CPU (up to ~170 k rays, the forearm near the
camera; open3d's ``cast_rays`` holds the GIL, so a thread would not run beside
physics), 30 frames a sim second, on one thread with physics and publishing: more
than a core, and the sim fell to RTF ~0.5 in those phases with the other core partly
idle. Here the cast runs in ``processes`` child processes (``python -m
tradedctl.sim.async_raycast``, fresh interpreters as ``sim.renderer``'s render process,
over ``multiprocessing.connection`` sockets), each on every ``processes``-th image row.

What it computes is unchanged: each child builds its own ``World`` (the node's static
bodies and camera) and casts ``RaycastCamera.cast`` on the parent's link and object
poses of the frame's sim time; the parent joins the bands and draws the Kinect noise
from the node's own ``World.rng`` (nothing else draws from it in the sim node).
Frames are cast one at a time, in order, and never dropped, so every frame equals the
in-loop caster's, noise included (tested, ``test_sim_node``). A frame keeps the stamp
of the state it shows and is published once cast, a cast's time later.

Measured (``system_load --seed 0``, nice 0, load 5.8-10.5 of which most is the launch
itself): in the loop RTF 0.828 / 0.835 / 0.859 (1.77 / 1.83 / 1.76 CPU s per sim s),
one process 0.754-0.854 in 7 runs (1.71-1.98), two processes 0.786 (2.03): the extra
process's IPC and the later frames (pose age at planning +0.02-0.03 s) cost about what
the overlap gains when the second core is busy anyway. It pays only with cores to spare.
"""
from __future__ import annotations

import numpy as np

from tradedctl.sim.child import Child, child_main


def _setup(kwargs):
    from tradedctl.sim.raycast import RaycastCamera
    from tradedctl.sim.world import World
    nthreads, rows = int(kwargs.pop("nthreads", 1)), kwargs.pop("rows", None)
    w = World(renderer="tiny", **kwargs)
    rc = RaycastCamera(w, nthreads=nthreads, rows=rows)

    def cast(msg):
        clean = rc.cast(*msg)
        # only this band's pixels travel back; None: nothing moved, the last band holds
        return None if clean is None else (clean[0][rc.pixels], clean[1][rc.pixels], rc.last_rays)
    return cast, w.close


class _Worker(Child):
    """One caster process (rows ``first, first + step, ...`` of the image)."""

    def __init__(self, kwargs: dict, timeout: float):
        super().__init__("tradedctl.sim.async_raycast", kwargs, "ray-cast", "tradedctl_raycast_", timeout)
        self.reply = None          # this frame's answer, once in
        self.last = None           # the band of the last cast: (depth values, seg values)


class AsyncRaycaster:
    """``RaycastCamera`` frames cast by ``processes`` child processes, each on every
    ``processes``-th image row; see the module docstring. The bands are joined and the
    Kinect noise added here, from ``rng`` (the node's ``World.rng``), so that the noise of
    every frame is the in-process caster's. One frame is in flight at a time:
    :meth:`request` it, :meth:`poll` (or :meth:`wait`) for it."""

    def __init__(self, seed: int = 0, noise: bool = False, camera=None, nthreads: int = 1, processes: int = 2,
                 rng=None, timeout: float = 120.0):
        from tradedctl.scene.camera import CameraModel
        from tradedctl.sim.raycast import RaycastCamera  # noqa: F401 - fail here, not in the child
        self.camera = camera or CameraModel()
        self.noise, self.rng = bool(noise), rng
        n = max(1, int(processes))
        H = self.camera.height
        self.workers = []
        try:
            for k in range(n):
                self.workers.append(_Worker(dict(seed=seed, noise=False, camera=self.camera, nthreads=nthreads,
                                                 rows=(k, H, n)), timeout))
        except RuntimeError:
            self.close()
            raise
        W = self.camera.width
        self.pixels = [(np.arange(k, H, n)[:, None] * W + np.arange(W)[None, :]).ravel() for k in range(n)]
        self.busy = None          # the sim time of the frame in flight
        self.error = None
        self.last_rays = 0
        self._composed = None     # the last clean frame: finish_clean's arrays

    def request(self, link_poses: dict, object_poses: dict, t: float) -> bool:
        """Start casting the frame of sim time ``t``; False (nothing sent) while one is in flight."""
        if self.busy is not None:
            return False
        for wk in self.workers:
            wk.reply = None
            wk.conn.send((link_poses, object_poses))
        self.busy = float(t)
        return True

    def poll(self, timeout: float = 0.0):
        """``(t, depth (H, W), seg (H, W))`` of the frame in flight once every band is cast,
        else None (also after a failure: ``error`` says what; the frame is then lost)."""
        import time
        from tradedctl.sim.raycast import add_noise, finish_clean
        if self.busy is None:
            return None
        end = time.monotonic() + timeout
        for wk in self.workers:
            if wk.reply is None:
                if not wk.conn.poll(max(0.0, end - time.monotonic())):
                    return None
                wk.reply = ("ok", wk.conn.recv())
        t, self.busy = self.busy, None
        bad = [r for _, r in (wk.reply for wk in self.workers) if isinstance(r, str)]
        if bad:
            self.error = bad[0]
            return None
        cam = self.camera
        moved = [wk.reply[1] is not None for wk in self.workers]
        self.last_rays = sum(wk.reply[1][2] for wk in self.workers if wk.reply[1] is not None)
        for wk in self.workers:
            if wk.reply[1] is not None:
                wk.last = wk.reply[1][:2]
        if any(moved) or self._composed is None:
            depth = np.empty(cam.height * cam.width, dtype=np.float32)
            seg = np.empty(cam.height * cam.width, dtype=np.int32)
            for pix, wk in zip(self.pixels, self.workers):
                depth[pix], seg[pix] = wk.last
            self._composed = finish_clean(depth, seg, cam)
        depth, seg = add_noise(*self._composed, self.rng if self.noise else None, cam)
        return t, depth, seg

    def wait(self, timeout: float = 30.0):
        """Block until the frame in flight is cast (see :meth:`poll`)."""
        return self.poll(timeout)

    def close(self):
        for wk in self.workers:
            wk.close()
        self.workers = []


if __name__ == "__main__":
    child_main(_setup)
