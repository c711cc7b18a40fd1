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

import os
import pickle
import secrets
import subprocess
import sys
import tempfile
from multiprocessing.connection import Client, Listener

from tradedctl.sim.world import Frame


def _serve(conn, kwargs):
    from tradedctl.sim.world import World
    w = World(**kwargs)
    conn.send("ready")
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):   # the parent went away
            break
        if msg is None:
            break
        try:
            w.apply_state(msg)
            f = w.render()
            conn.send((f.rgb, f.depth, f.seg, f.time))
        except Exception as e:  # never die on one bad snapshot
            conn.send(repr(e))
    w.close()


class AsyncRenderer:
    """A render mirror in a child process; see the module docstring."""

    def __init__(self, seed: int = 0, noise: bool = False, camera=None, timeout: float = 120.0):
        self._dir = tempfile.TemporaryDirectory(prefix="tradedctl_render_")
        address = os.path.join(self._dir.name, "sock")
        key = secrets.token_bytes(16)
        listener = Listener(address, family="AF_UNIX", authkey=key)
        env = dict(os.environ, OMP_NUM_THREADS="1")
        args = pickle.dumps(dict(seed=seed, noise=noise, camera=camera)).hex()
        self._proc = subprocess.Popen([sys.executable, "-m", "tradedctl.sim.renderer", address, key.hex(), args],
                                      env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        try:
            listener._listener._socket.settimeout(timeout)
            self._conn = listener.accept()
        except OSError as e:
            self._proc.kill()
            raise RuntimeError(f"render process did not connect: {e}") from None
        finally:
            listener.close()
        if not self._conn.poll(timeout) or self._conn.recv() != "ready":
            self._proc.kill()
            raise RuntimeError("render process did not start")
        from tradedctl.scene.camera import CameraModel
        self.camera = camera or CameraModel()
        self.busy = False
        self.error = None

    def request(self, state: dict) -> bool:
        """Start rendering a snapshot; False (nothing sent) when one is still in flight."""
        if self.busy:
            return False
        self._conn.send(state)
        self.busy = True
        return True

    def poll(self, timeout: float = 0.0):
        """The finished Frame, or None if not ready (or failed: see ``error``)."""
        if not self.busy or not self._conn.poll(timeout):
            return None
        out = self._conn.recv()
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

    def close(self):
        try:
            self._conn.send(None)
        except Exception:
            pass
        try:
            self._proc.wait(5)
        except subprocess.TimeoutExpired:
            self._proc.kill()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


if __name__ == "__main__":
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C goes to the parent; we stop on EOF
    _address, _key, _args = sys.argv[1:4]
    _conn = Client(_address, family="AF_UNIX", authkey=bytes.fromhex(_key))
    _serve(_conn, pickle.loads(bytes.fromhex(_args)))
