"""Frames and the table: where things are, in one place.

``world`` is the floor; Baxter's ``base`` (torso) stands 0.93 m above it, as
in Rethink's Gazebo world. The table top is at base z = -0.15 (world 0.78 m),
in reach of both arms; objects are placed in the region that the right arm
reaches with a top grasp (reference: baxter-planning-intent.md section 1.5).
"""
import numpy as np

from tradedctl.geometry import make_pose

BASE_HEIGHT = 0.93
WORLD_T_BASE = make_pose(t=(0.0, 0.0, BASE_HEIGHT))

#: Table top surface height in the base frame.
TABLE_TOP_Z = -0.15
#: Table top as an axis-aligned box in the base frame: centre and full size.
TABLE_CENTER = np.array([0.80, -0.20, TABLE_TOP_Z - 0.025])
TABLE_SIZE = np.array([0.80, 1.40, 0.05])
TABLE_HEIGHT_WORLD = BASE_HEIGHT + TABLE_TOP_Z

#: Region (base frame x, y ranges) where scene objects are placed.
PLACEMENT_X = (0.50, 0.75)
PLACEMENT_Y = (-0.65, -0.05)
#: Minimum gap between the footprints of two placed objects.
PLACEMENT_GAP = 0.04
