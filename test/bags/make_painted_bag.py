"""Writes test/bags/initializer_painted.bag: one rendered RGB-D frame of all
seven objects painted in colours the detector never saw in training (hues
of ``perception.dataset.HELDOUT_TEST_HUE``, inside the hue band held out of
every training render), seen by a camera pitched 45 deg from 1 m, azimuth 125 deg (not the head
camera's constant pose), whose pose is in the bag as /tf_static
``base`` -> ``head_camera``. Same topics as make_initializer_bag.py (and its
writer). Run: python test/bags/make_painted_bag.py (committed output)."""
from pathlib import Path

import numpy as np

from make_initializer_bag import main as write_bag
from tradedctl.perception.dataset import random_appearance
from tradedctl.scene.camera import camera_pose
from tradedctl.scene.catalogue import OBJECT_NAMES

SEED = 24


def main(path=Path(__file__).with_name("initializer_painted.bag")):
    app = random_appearance(np.random.default_rng(SEED), "heldout")
    print({n: tuple(round(c, 2) for c in rgba[:3]) for n, rgba in app["object_rgba"].items()})
    return write_bag(path, names=list(OBJECT_NAMES), seed=SEED, appearance=app,
                     T_base_camera=camera_pose(45.0, 1.0, azimuth_deg=125.0), tf=True)


if __name__ == "__main__":
    print(main())
