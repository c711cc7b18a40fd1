"""A helper process of the sim node: a fresh interpreter (``python -m <module>``,
never a fork, since pybullet does not survive one, and never multiprocessing's spawn,
which would re-run the caller's main script), talking over an authenticated
``multiprocessing.connection`` Unix socket. One idea in one place for
``sim.renderer`` (the RGB render mirror) and ``sim.async_raycast`` (ray-cast bands).

Parent side: :class:`Child`. Child side: ``if __name__ == "__main__": child_main(setup)``,
where ``setup(kwargs)`` builds what the child needs and returns ``(handle, close)``:
the function that answers one request, and the one that frees it at the end; the child says "ready" once built and stops on ``None`` or when
the parent goes away. A request that raises is answered with its ``repr`` (a str), so
one bad request never kills the child.
"""
from __future__ import annotations

import os
import pickle
import secrets
import subprocess
import sys
import tempfile
from multiprocessing.connection import Client, Listener
from typing import Callable


class Child:
    """``python -m module`` started with ``kwargs`` (pickled); ``conn`` is its connection
    once it said "ready". RuntimeError (naming ``what``) when it does not connect or start
    within ``timeout`` s."""

    def __init__(self, module: str, kwargs: dict, what: str, prefix: str, timeout: float = 120.0):
        self._dir = tempfile.TemporaryDirectory(prefix=prefix)
        address = os.path.join(self._dir.name, "sock")
        key = secrets.token_bytes(16)
        listener = Listener(address, family="AF_UNIX", authkey=key)
        env = dict(os.environ, OMP_NUM_THREADS="1")
        self.proc = subprocess.Popen([sys.executable, "-m", module, address, key.hex(), pickle.dumps(kwargs).hex()],
                                     env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        try:
            listener._listener._socket.settimeout(timeout)
            self.conn = listener.accept()
        except OSError as e:
            self.proc.kill()
            raise RuntimeError(f"{what} process did not connect: {e}") from None
        finally:
            listener.close()
        if not self.conn.poll(timeout) or self.conn.recv() != "ready":
            self.proc.kill()
            raise RuntimeError(f"{what} process did not start")

    def close(self):
        try:
            self.conn.send(None)
        except Exception:
            pass
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()

    def __del__(self):
        try:
            self.close()
        except Exception:    # half built, or at interpreter exit
            pass


def child_main(setup: Callable[[dict], tuple]):
    """The child's main: connect to the parent (``sys.argv``), build ``handle, close =
    setup(kwargs)``, say "ready", answer every request with ``handle(request)``, then
    ``close()``."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C goes to the parent; we stop on EOF
    address, key, args = sys.argv[1:4]
    conn = Client(address, family="AF_UNIX", authkey=bytes.fromhex(key))
    handle, close = setup(pickle.loads(bytes.fromhex(args)))
    conn.send("ready")
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):    # the parent went away
            break
        if msg is None:
            break
        try:
            out = handle(msg)
        except Exception as e:  # never die on one bad request
            out = repr(e)
        conn.send(out)
    close()
