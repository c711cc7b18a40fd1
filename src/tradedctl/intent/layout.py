"""Table layouts for intent: catalogue objects (three in the paper, any number
from 1 to 7 here) in the placement region.

Positions are object frame origins (centre of the bottom face, on the table
top) in the base frame, ordered left to right as the robot sees them
(:func:`tradedctl.intent.features.order_objects`). Grab points are where a
person's palm ends up for a ``top`` grab (above the object) or a ``right``
grab (beside it, on the robot's right, -y_base).

The placement here is a light, dependency-free copy of the *rule* of the
simulated world (placement region and footprint gap of ``scene/workspace``);
the sim's ``World.set_scene`` places real bodies, this only needs
non-overlapping footprints for the features.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradedctl.intent.features import order_objects
from tradedctl.scene import catalogue, workspace

DIRECTIONS = ("top", "right")


def grab_offset(name: str, direction: str) -> np.ndarray:
    """The nominal palm position for grabbing catalogue object ``name`` from ``direction``,
    relative to the object's origin: 3 cm above its top; or beside it, 3.5 cm beyond half
    its footprint, at 0.55 of its height."""
    ex, ey, ez = catalogue.spec(name).extents
    if direction == "top":
        return np.array([0.0, 0.0, ez + 0.03])
    if direction == "right":
        return np.array([0.0, -(max(ex, ey) / 2 + 0.035), 0.55 * ez])
    raise ValueError(f"unknown direction {direction!r}; known: {DIRECTIONS}")


@dataclass
class Layout:
    names: list          # catalogue names, left to right
    positions: np.ndarray  # (n, 3) base frame

    @classmethod
    def from_dict(cls, positions: dict) -> "Layout":
        if len(positions) < 1:
            raise ValueError("a layout has at least one object")
        names = order_objects(positions)
        return cls(names, np.array([np.asarray(positions[n], dtype=float).reshape(3) for n in names]))

    def as_dict(self) -> dict:
        return {n: self.positions[i].copy() for i, n in enumerate(self.names)}

    def index(self, name: str) -> int:
        if name not in self.names:
            raise ValueError(f"{name!r} is not in the layout {self.names}")
        return self.names.index(name)

    def grab_point(self, name: str, direction: str) -> np.ndarray:
        """Nominal palm position (base frame) for grabbing ``name`` from ``direction``."""
        offset = grab_offset(name, direction)
        return self.positions[self.index(name)] + offset


def random_layout(seed: int, names=None, n: int = 3) -> Layout:
    """``n`` objects (random catalogue names unless given) at random, non-overlapping
    footprints in the placement region; seeded. ``n = 3`` gives the layouts of
    earlier releases (same seeds, same layouts)."""
    rng = np.random.default_rng(seed)
    if names is None:
        names = list(rng.choice(catalogue.OBJECT_NAMES, size=n, replace=False))
    names = [str(n) for n in names]
    for n in names:
        catalogue.spec(n)
    if len(names) != 3:          # the sim's own placement (polygon footprints): 7 objects fit
        from tradedctl.scene.scenes import place
        return Layout.from_dict({k: T[:3, 3] for k, T in place(names, seed).items()})
    radius = {n: 0.5 * float(np.hypot(*catalogue.spec(n).extents[:2])) for n in names}
    for _ in range(20000):
        pos = {}
        for n in names:
            x = rng.uniform(*workspace.PLACEMENT_X)
            y = rng.uniform(*workspace.PLACEMENT_Y)
            if all(np.hypot(x - q[0], y - q[1]) >= radius[n] + radius[m] + workspace.PLACEMENT_GAP
                   for m, q in pos.items()):
                pos[n] = np.array([x, y, workspace.TABLE_TOP_Z])
            else:
                break
        if len(pos) == len(names):
            return Layout.from_dict(pos)
    raise ValueError(f"cannot place {names} in the placement region")


#: The four training layouts and the held-out test layout (seeds of random_layout).
TRAIN_LAYOUT_SEEDS = (11, 12, 13, 14)
TEST_LAYOUT_SEED = 21
VALIDATION_LAYOUT_SEED = 22     # for choosing between trained models, never the test layout
