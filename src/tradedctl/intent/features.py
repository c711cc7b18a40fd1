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

Beyond the paper, the same function appends the vectors from the palm to each
object (base frame, m; columns 8-16, object 0's x y z first). Their norms are
features 0-2; their directions are what the temporal model needs to see
*where the hand is heading* early in the reach. The paper's MLP reads
columns 0-7 only (:data:`N_FEATURES`); the GRU reads all :data:`N_INPUTS`.

Objects are ordered as the user sees them from the robot's point of view,
left to right (base y descending): :func:`order_objects` is that order and
every caller uses it, so object class *i* always means "the i-th object
from the left".
"""
from __future__ import annotations

import numpy as np

from tradedctl.intent.hand import HandArrays, HandFrame, LeapMapping, stack_frames

N_FEATURES = 8                 # the paper's eight
N_INPUTS = N_FEATURES + 9      # ... and the palm -> object vectors
FEATURE_NAMES = ("dist_obj0", "dist_obj1", "dist_obj2", "palm_x", "direction_x",
                 "normal_x", "normal_y", "yaw") + tuple(
                     f"vec_obj{i}_{c}" for i in range(3) for c in "xyz")


def order_objects(object_positions: dict) -> list:
    """Names of a {name: base position} layout, left to right as seen by the robot."""
    return sorted(object_positions, key=lambda n: (-float(np.asarray(object_positions[n])[1]), n))


def features(hand, object_positions, mapping: LeapMapping) -> np.ndarray:
    """The features of one frame (-> (17,)) or of a sequence (-> (N, 17)): the
    paper's eight, then the palm -> object vectors.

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
    vec = obj[None, :, :] - palm_base[:, None, :]                      # (N, 3, 3)
    dist = np.linalg.norm(vec, axis=2)                                  # (N, 3)
    X = np.column_stack([dist, hand.palm[:, 0], hand.direction[:, 0],
                         hand.normal[:, 0], hand.normal[:, 1], hand.yaw,
                         vec.reshape(-1, 9)]).astype(np.float32)
    return X[0] if single else X
