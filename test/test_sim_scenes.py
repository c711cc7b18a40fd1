"""Seeded placement (scene.scenes): deterministic, non-overlapping, in the region, errors for bad input."""
import numpy as np
import pytest

from tradedctl.geometry import rot_z
from tradedctl.scene import scenes, workspace
from tradedctl.scene.catalogue import OBJECT_NAMES


def test_polygon_distance():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert scenes.polygon_distance(sq, sq + [2, 0]) == pytest.approx(1.0)
    assert scenes.polygon_distance(sq, sq + [0.5, 0.5]) == 0.0
    assert scenes.polygon_distance(sq, sq + [2, 2]) == pytest.approx(np.sqrt(2))


@pytest.mark.parametrize("seed", range(5))
def test_seven_objects_fit_apart(seed):
    poses = scenes.place(OBJECT_NAMES, seed)
    again = scenes.place(OBJECT_NAMES, seed)
    assert all(np.array_equal(poses[n], again[n]) for n in OBJECT_NAMES)
    polys = {}
    for n, T in poses.items():
        assert workspace.PLACEMENT_X[0] <= T[0, 3] <= workspace.PLACEMENT_X[1]
        assert workspace.PLACEMENT_Y[0] <= T[1, 3] <= workspace.PLACEMENT_Y[1]
        assert T[2, 3] == workspace.TABLE_TOP_Z and np.allclose(T[:3, 2], [0, 0, 1])
        polys[n] = scenes.footprint(n) @ T[:2, :2].T + T[:2, 3]
    names = list(poses)
    for i in range(len(names)):
        for j in range(i):
            assert scenes.polygon_distance(polys[names[i]], polys[names[j]]) >= workspace.PLACEMENT_GAP - 1e-9
    other = scenes.place(OBJECT_NAMES, seed + 100)
    assert not np.allclose(other["cup"], poses["cup"])


def test_bad_scenes():
    with pytest.raises(ValueError, match="unknown object"):
        scenes.place(["cup", "banana"], 0)
    with pytest.raises(ValueError, match="repeated"):
        scenes.place(["cup", "cup"], 0)
    with pytest.raises(ValueError, match="cannot place"):
        scenes.place(["bowl", "teapot"], 0, x_range=(0.6, 0.62), y_range=(-0.3, -0.28))
