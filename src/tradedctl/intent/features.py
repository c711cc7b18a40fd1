"""The paper's eight intent features, in ONE function used by training,
evaluation, the library predictor and the ``intent`` node.

For each hand frame (paper, "Grasp Intention Prediction"):

====  =====================================================================
0-2   distance (m) from the palm, mapped into the base frame by
      :class:`~tradedctl.intent.hand.LeapMapping`, to each of the three
      objects (object frame origins in the base frame, in layout order)
3     x of the palm position (Leap frame, m)
4     x of the hand direction (Leap frame, unit vector)
5-6   x and y of the palm normal (Leap frame, unit vector)
7     rotation of the hand about the Leap y axis (the SDK's yaw, rad)
====  =====================================================================

Objects are ordered as the user sees them from the robot's point of view,
left to right (base y descending): :func:`order_objects` is that order and
every caller uses it, so object class *i* always means "the i-th object
from the left".
"""
from __future__ import annotations

import numpy as np

from tradedctl.intent.hand import HandArrays, HandFrame, LeapMapping, stack_frames

N_FEATURES = 8
FEATURE_NAMES = ("dist_obj0", "dist_obj1", "dist_obj2", "palm_x", "direction_x",
                 "normal_x", "normal_y", "yaw")


def order_objects(object_positions: dict) -> list:
    """Names of a {name: base position} layout, left to right as seen by the robot."""
    return sorted(object_positions, key=lambda n: (-float(np.asarray(object_positions[n])[1]), n))


def features(hand, object_positions, mapping: LeapMapping) -> np.ndarray:
    """The eight features of one frame (-> (8,)) or of a sequence (-> (N, 8)).

    ``hand``: a :class:`HandFrame`, a list of them or :class:`HandArrays`;
    ``object_positions``: (3, 3) base-frame positions in class order.
    """
    single = isinstance(hand, HandFrame)
    if single:
        hand = stack_frames([hand])
    elif not isinstance(hand, HandArrays):
        hand = stack_frames(hand)
    obj = np.asarray(object_positions, dtype=float).reshape(-1, 3)
    if obj.shape[0] != 3:
        raise ValueError(f"need the positions of 3 objects, got {obj.shape[0]}")
    palm_base = mapping.to_base(hand.palm)                              # (N, 3)
    dist = np.linalg.norm(palm_base[:, None, :] - obj[None, :, :], axis=2)  # (N, 3)
    X = np.column_stack([dist, hand.palm[:, 0], hand.direction[:, 0],
                         hand.normal[:, 0], hand.normal[:, 1], hand.yaw]).astype(np.float32)
    return X[0] if single else X
