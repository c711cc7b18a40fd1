"""Render the head camera in a second process, so physics and /clock keep real time.

TinyRenderer needs ~0.3 s for a 640x480 frame on this CPU, far longer than
a physics step. ``AsyncRenderer`` keeps a mirror ``World`` in a child
process (``python -m tradedctl.sim.renderer``, talking over a
``multiprocessing.connection`` socket; a fresh interpreter, never a fork,
since pybullet does not survive a fork and spawn would re-run the caller's
main script);
``request(world.state())`` hands it a snapshot, and ``poll()`` returns the
``Frame`` of that snapshot (stamped with the snapshot's sim time) once it is
ready. One request is in flight at a time. The mirror applies the state
kinematically (``World.apply_state``) and runs no physics.
"""
from __future__ import annotations

from tradedctl.sim.child import Child, child_main
from tradedctl.sim.world import Frame


def _setup(kwargs):
    from tradedctl.sim.world import World
    w = World(**kwargs)

    def render(state):
        w.apply_state(state)
        f = w.render()
        return f.rgb, f.depth, f.seg, f.time
    return render, w.close


class AsyncRenderer(Child):
    """A render mirror in a child process; see the module docstring."""

    def __init__(self, seed: int = 0, noise: bool = False, camera=None, timeout: float = 120.0):
        super().__init__("tradedctl.sim.renderer", dict(seed=seed, noise=noise, camera=camera), "render",
                         "tradedctl_render_", timeout)
        from tradedctl.scene.camera import CameraModel
        self.camera = camera or CameraModel()
        self.busy = False
        self.error = None

    def request(self, state: dict) -> bool:
        """Start rendering a snapshot; False (nothing sent) when one is still in flight."""
        if self.busy:
            return False
        self.conn.send(state)
        self.busy = True
        return True

    def poll(self, timeout: float = 0.0):
        """The finished Frame, or None if not ready (or failed: see ``error``)."""
        if not self.busy or not self.conn.poll(timeout):
            return None
        out = self.conn.recv()
        self.busy = False
        if isinstance(out, str):
            self.error = out
            return None
        rgb, depth, seg, t = out
        return Frame(rgb, depth, seg, self.camera, t)

    def render(self, state: dict, timeout: float = 30.0):
        """Blocking: render one snapshot."""
        while self.busy:
            self.poll(timeout)
        self.request(state)
        return self.poll(timeout)


if __name__ == "__main__":
    child_main(_setup)
