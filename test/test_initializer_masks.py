"""The initializer's mask erosion (session 11): computed on the mask's box, the same mask as a
whole-image binary_erosion, masks at the image's edges and corners included."""
import numpy as np
from scipy.ndimage import binary_erosion

from tradedctl.perception.initializer import _erode


def test_the_boxed_erosion_is_the_whole_image_erosion():
    rng = np.random.default_rng(7)
    masks = []
    for _ in range(40):
        m = np.zeros((48, 64), bool)
        v, u = rng.integers(-5, 48), rng.integers(-5, 64)
        m[max(0, v):v + rng.integers(2, 20), max(0, u):u + rng.integers(2, 20)] = True
        m &= rng.random(m.shape) > 0.1        # holes and ragged edges
        masks.append(m)
    masks += [np.ones((48, 64), bool), np.zeros((48, 64), bool)]
    n_edge = 0
    for m in masks:
        n_edge += bool(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
        for it in (1, 2):
            assert np.array_equal(_erode(m, it), binary_erosion(m, iterations=it))
    assert n_edge >= 5      # the image's edges were tried
