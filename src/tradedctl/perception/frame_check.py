"""Depth-frame validation: what every depth consumer checks before a filter
(or the initialiser) sees a frame, and where initial poses must lie.

A depth frame is *rejected* (``FrameRejected``, a ``ValueError``, with the
reason) when

* its size is not the camera's, or it has too few valid pixels;
* too many of its finite values lie outside ``[near, far]`` (metres written
  as millimetres, 1e30, a byte-swapped image read the wrong way round): more
  than ``max_out_of_range`` of the finite pixels. Fewer stray values are set
  to NaN (no return), as the camera itself would;
* (:class:`FrameValidator` only, which keeps a short history) its
  valid-pixel statistics jump implausibly against the last accepted frames:
  the valid-pixel share falls below ``min_valid_ratio`` times, or the median
  depth moves by more than ``max_median_change`` (relative) from, their
  median. A real change of view (the head turns) is accepted again after
  ``rebaseline_after`` consecutive such frames, which then become the new
  reference.

Validation never touches the image it was given (it returns a cleaned
copy), and the history moves only with accepted frames, so a rejected frame
leaves everything as it was. :func:`byte_order_hint` tells a wrong
``is_bigendian`` flag from other garbage, for the message.

:func:`pose_in_view` is the rule for initial poses: the object's centre
must lie in front of the camera within ``[near, far]`` and project inside
the image, with some of its bounding sphere visible.

Written here (not a library): the checks are a few numpy reductions over
the image, specific to this package's camera model and parameters.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from tradedctl.params import dataclass_from

__all__ = ["FrameRejected", "FrameCheckParams", "check_depth", "FrameValidator", "byte_order_hint",
           "pose_in_view"]


class FrameRejected(ValueError):
    """A depth frame that no filter may see (the message says why)."""


@dataclass
class FrameCheckParams:
    near: float = 0.2                 # m; below: no plausible return of a Kinect-like camera
    far: float = 8.0                  # m
    max_out_of_range: float = 0.05    # share of the finite pixels allowed outside [near, far]
    min_valid_pixels: int = 50        # after downsampling would leave ~nothing
    min_valid_ratio: float = 0.5      # valid share vs the recent median: below = a jump
    max_median_change: float = 0.3    # relative change of the median depth: above = a jump
    history: int = 15                 # accepted frames kept for the reference statistics
    rebaseline_after: int = 10        # consecutive jump rejections accepted as a new view

    @classmethod
    def from_params(cls, p: dict | None) -> "FrameCheckParams":
        return dataclass_from(cls, p)


def check_depth(depth, params: FrameCheckParams | None = None, shape=None) -> np.ndarray:
    """The stateless checks: a cleaned float32 copy (NaN = no return, stray
    out-of-range values dropped) or FrameRejected saying why."""
    p = params or FrameCheckParams()
    d = np.array(depth, dtype=np.float32, copy=True)
    if d.ndim != 2:
        raise FrameRejected(f"depth image must be 2-D, got shape {d.shape}")
    if shape is not None and tuple(d.shape) != tuple(shape):
        raise FrameRejected(f"depth image is {d.shape[1]}x{d.shape[0]}, expected {shape[1]}x{shape[0]}")
    fin = np.isfinite(d) & (d > 0)          # zeros are never depth
    n_fin = int(np.count_nonzero(fin))
    if n_fin < p.min_valid_pixels:
        raise FrameRejected(f"depth image has {n_fin} valid pixels (< {p.min_valid_pixels})")
    inr = fin & (d >= p.near) & (d <= p.far)
    n_in = int(np.count_nonzero(inr))
    out = n_fin - n_in
    if out > p.max_out_of_range * n_fin:
        med = float(np.median(d[fin]))
        raise FrameRejected(f"{100.0 * out / n_fin:.0f} % of the depth values lie outside [{p.near:g}, {p.far:g}] m "
                            f"(median {med:.4g} m): wrong units or byte order?")
    if n_in < p.min_valid_pixels:
        raise FrameRejected(f"depth image has {n_in} pixels in range (< {p.min_valid_pixels})")
    d[~inr] = np.nan
    return d


class FrameValidator:
    """:func:`check_depth` plus the jump test against the recent accepted frames."""

    def __init__(self, params: FrameCheckParams | None = None):
        self.params = params or FrameCheckParams()
        self._hist: deque = deque(maxlen=max(1, int(self.params.history)))
        self._jumps = 0
        self.accepted = 0
        self.rejected = 0
        self.last_reason = ""

    def reset(self):
        self._hist.clear()
        self._jumps = 0

    @staticmethod
    def stats(d) -> tuple[float, float]:
        ok = np.isfinite(d)
        share = float(np.count_nonzero(ok)) / max(1, d.size)
        return share, float(np.median(d[ok])) if share > 0 else float("nan")

    def peek(self, depth, shape=None):
        """(cleaned depth, its statistics) or FrameRejected; changes nothing."""
        p = self.params
        d = check_depth(depth, p, shape)
        share, med = self.stats(d)
        if self._hist and self._jumps < p.rebaseline_after:
            ref_share = float(np.median([h[0] for h in self._hist]))
            ref_med = float(np.median([h[1] for h in self._hist]))
            if share < p.min_valid_ratio * ref_share:
                raise FrameRejected(f"valid pixels fell to {100 * share:.0f} % of the image from "
                                    f"{100 * ref_share:.0f} %: an implausible jump")
            if abs(med - ref_med) > p.max_median_change * ref_med:
                raise FrameRejected(f"median depth made an implausible jump from {ref_med:.3f} m to {med:.3f} m")
        return d, (share, med)

    def commit(self, st):
        """Record an accepted frame's statistics (from :meth:`peek`)."""
        if self._jumps >= self.params.rebaseline_after:
            self._hist.clear()
        self._jumps = 0
        self._hist.append(st)
        self.accepted += 1

    def note_rejection(self, e: Exception):
        self.rejected += 1
        self.last_reason = str(e)
        if "jump" in str(e):
            self._jumps += 1

    def check(self, depth, shape=None) -> np.ndarray:
        """The cleaned depth of an accepted frame (the history moves on), or
        FrameRejected (the history stays, except the count of consecutive jumps)."""
        try:
            d, st = self.peek(depth, shape)
        except FrameRejected as e:
            self.note_rejection(e)
            raise
        self.commit(st)
        return d


def byte_order_hint(raw: np.ndarray, dtype: str, is_bigendian: bool, scale: float,
                    params: FrameCheckParams | None = None) -> str:
    """'' or a sentence when the image's data read in range only with the other
    byte order. ``raw``: the (H, W*bytes) uint8 rows; ``dtype``: 'f4' or 'u2';
    ``scale``: metres per unit (1 or 0.001)."""
    p = params or FrameCheckParams()

    def share(big):
        with np.errstate(all="ignore"):
            a = raw.copy().view(np.dtype((">" if big else "<") + dtype)).astype(np.float64) * scale
        fin = np.isfinite(a) & (a > 0)
        if not fin.any():
            return 0.0
        return float(np.count_nonzero(fin & (a >= p.near) & (a <= p.far))) / float(np.count_nonzero(fin))

    said, other = share(bool(is_bigendian)), share(not is_bigendian)
    if other > 0.9 and said < 0.5:
        flag = "big" if is_bigendian else "little"
        return (f"is_bigendian={int(bool(is_bigendian))} says {flag}-endian, but the data are in range only "
                f"read the other way ({100 * other:.0f} % vs {100 * said:.0f} %)")
    return ""


def pose_in_view(camera, T_cam_obj, radius: float = 0.0, near: float | None = None,
                 far: float | None = None, offset=None) -> str:
    """'' when the object (centre ``T_cam_obj @ offset``, bounding ``radius``)
    can be seen by ``camera``, else why not."""
    T = np.asarray(T_cam_obj, dtype=float)
    c = T[:3, :3] @ (np.zeros(3) if offset is None else np.asarray(offset, float)) + T[:3, 3]
    near = camera.near if near is None else near
    far = camera.far if far is None else far
    z = float(c[2])
    if not np.all(np.isfinite(c)):
        return "pose is not finite"
    if z <= 0:
        return f"pose is behind the camera (z = {z:.3f} m)"
    dist = float(np.linalg.norm(c))
    if z + radius < near or dist - radius > far:
        return f"pose is {dist:.2f} m from the camera, outside its range [{near:g}, {far:g}] m"
    u = camera.fx * c[0] / z + camera.cx
    v = camera.fy * c[1] / z + camera.cy
    r_px = camera.fx * radius / z
    if u < -r_px or u > camera.width - 1 + r_px or v < -r_px or v > camera.height - 1 + r_px:
        return f"pose projects to pixel ({u:.0f}, {v:.0f}), outside the {camera.width}x{camera.height} image"
    return ""
