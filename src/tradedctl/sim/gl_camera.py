"""The sim's GL camera: pybullet rendering of ``scene.camera.CameraModel``.

The OpenGL view and projection matrices are built from the model's ``K`` and
``T_base_camera`` so that a point projected with camera_info + tf lands on the
pixel where it is rendered (checked against the analytic table-plane depth to
< 0.2 mm). Rendering uses pybullet's EGL plugin (mesa llvmpipe, no GPU needed)
when it loads, else TinyRenderer (whose half-pixel sampling offset is
compensated); ``renderer=`` / env ``TRADEDCTL_RENDERER`` pick one. Depth is
the z-buffer linearised to metres (distance along the optical axis, as a
Kinect reports), NaN where nothing is seen or outside ``[near, far]``;
optional Kinect noise (``CameraModel.add_noise``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pybullet as p

from tradedctl.geometry import invert
from tradedctl.scene.camera import CameraModel

#: Rendering z-buffer planes (the valid depth range is the camera's near/far).
RENDER_NEAR = 0.05
RENDER_FAR = 8.0
#: TinyRenderer's sampling offset (pixels), measured against the analytic table plane
#: (the EGL renderer needs none).
TINY_DU = float(os.environ.get("TRADEDCTL_TINY_DU", -0.5))
TINY_DV = float(os.environ.get("TRADEDCTL_TINY_DV", 0.5))
#: Default renderer: "auto" = pybullet's EGL plugin (mesa llvmpipe, ~5x faster than TinyRenderer
#: on this CPU) when it loads, else TinyRenderer. Env TRADEDCTL_RENDERER overrides.
RENDERER = os.environ.get("TRADEDCTL_RENDERER", "auto")
_EGL_CLIENTS = set()   # pybullet clients of this process that render with EGL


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


def load_renderer(cid: int, which: str) -> str:
    """``egl`` (pybullet's EGL plugin, mesa llvmpipe on a CPU), ``tiny`` (TinyRenderer) or
    ``auto`` (EGL when it loads, else tiny) for pybullet client ``cid``. Must run before
    any body is created."""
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
        if p.loadPlugin(egl.get_filename(), "_eglRendererPlugin", physicsClientId=cid) < 0:
            raise RuntimeError("the EGL plugin did not load")
        _EGL_CLIENTS.add(cid)
        return "egl"
    except Exception:
        if which == "egl":
            raise
        return "tiny"


def release_renderer(cid: int):
    _EGL_CLIENTS.discard(cid)


def render(cid: int, renderer: str, cam: CameraModel, T_world_camera, class_of_body: dict, light_direction,
           noise: bool, rng, time: float) -> Frame:
    """RGB-D + segmentation frame of ``cam`` at ``T_world_camera`` in pybullet client ``cid``
    (``class_of_body``: body id -> catalogue class id; others are 0)."""
    view = view_matrix(T_world_camera)
    proj = projection_matrix(cam, dv=TINY_DV if renderer == "tiny" else 0.0, du=TINY_DU if renderer == "tiny" else 0.0)
    _, _, rgba, zbuf, segbuf = p.getCameraImage(
        cam.width, cam.height, _gl(view), _gl(proj), renderer=p.ER_TINY_RENDERER, shadow=0,
        lightDirection=[float(v) for v in light_direction], flags=p.ER_NO_SEGMENTATION_MASK * 0,
        physicsClientId=cid)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(cam.height, cam.width)
    segbuf = np.asarray(segbuf, dtype=np.int64).reshape(cam.height, cam.width)
    n, f = RENDER_NEAR, RENDER_FAR
    depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
    body = np.where(segbuf >= 0, segbuf & ((1 << 24) - 1), -1)
    depth[(body < 0) | ~(depth >= cam.near) | ~(depth <= cam.far)] = np.nan
    seg = np.zeros(body.shape, dtype=np.int32)
    for b, c in class_of_body.items():
        seg[body == b] = c
    if noise:
        depth = cam.add_noise(depth, rng)
        depth[~((depth >= cam.near) & (depth <= cam.far))] = np.nan
    return Frame(rgba[..., :3].copy(), depth, seg, cam, time)
