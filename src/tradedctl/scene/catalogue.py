"""The one object catalogue: the paper's seven objects.

Names, class ids (Mask R-CNN label = ``class_id``; 0 is background), sizes,
colours and masses live here and nowhere else. Meshes are shipped as
``meshes/<name>.obj`` (made by ``python -m tradedctl.scene.make_meshes``),
in metres, with the object frame at the centre of the bottom face
(z up, resting on the table at z = 0 of the object frame).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from tradedctl import PACKAGE_ROOT

OBJECT_NAMES = ("cube", "sphere", "lego_toy", "teapot", "cup", "jug", "bowl")
MESH_PACKAGE = "tradedctl"
MESH_DIRECTORY = "meshes"


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    class_id: int            # 1..7, Mask R-CNN label
    extents: tuple           # approximate (x, y, z) size in metres
    rgba: tuple              # render colour
    mass: float              # kg
    concave: bool            # needs convex decomposition for collision
    symmetry: str = "none"   # rotations that leave the shape unchanged (see SYMMETRIES)

    @property
    def mesh_file(self) -> str:
        return f"{self.name}.obj"

    @property
    def mesh_path(self) -> Path:
        return mesh_dir() / self.mesh_file


_SPECS = (
    ObjectSpec("cube", 1, (0.04, 0.04, 0.04), (0.85, 0.10, 0.10, 1.0), 0.10, False, "cube"),
    ObjectSpec("sphere", 2, (0.04, 0.04, 0.04), (0.10, 0.35, 0.90, 1.0), 0.10, False, "full"),
    ObjectSpec("lego_toy", 3, (0.064, 0.032, 0.028), (0.95, 0.85, 0.10, 1.0), 0.05, False, "z2"),
    ObjectSpec("teapot", 4, (0.223, 0.14, 0.13), (0.60, 0.20, 0.75, 1.0), 0.40, True, "none"),
    ObjectSpec("cup", 5, (0.112, 0.08, 0.10), (0.10, 0.75, 0.25, 1.0), 0.15, True, "none"),
    ObjectSpec("jug", 6, (0.144, 0.114, 0.18), (0.95, 0.50, 0.10, 1.0), 0.40, True, "none"),
    ObjectSpec("bowl", 7, (0.15, 0.15, 0.06), (0.10, 0.80, 0.85, 1.0), 0.20, True, "z"),
)
CATALOGUE = {s.name: s for s in _SPECS}

# What ``ObjectSpec.symmetry`` means (rotations about the object's own axes,
# z up through the centre of the bottom face):
#   none  no symmetry: teapot, jug, and the cup (a body of revolution whose
#         handle breaks it: its yaw matters to a grasp that avoids or takes it)
#   z2    a half turn about z: the 2x4 lego brick (studs up, so no flip)
#   z     any rotation about z: the bowl
#   cube  the 24 rotations of a cube about its centre
#   full  every rotation: the sphere
SYMMETRIES = ("none", "z2", "z", "cube", "full")
#: The objects whose yaw about their own vertical axis the declared symmetry does not hide
#: (none: teapot, cup, jug; z2: the lego brick): those the pooled rotation figures cover.
ASYMMETRIC = tuple(n for n in OBJECT_NAMES if CATALOGUE[n].symmetry in ("none", "z2"))


def spec(name: str) -> ObjectSpec:
    """The spec of one object; ValueError names the known ones."""
    try:
        return CATALOGUE[name]
    except KeyError:
        raise ValueError(f"unknown object {name!r}; known: {', '.join(OBJECT_NAMES)}") from None


def name_of_class(class_id: int) -> str:
    return OBJECT_NAMES[int(class_id) - 1]


def mesh_dir() -> Path:
    return Path(os.environ.get("TRADEDCTL_MESH_DIR", PACKAGE_ROOT / MESH_DIRECTORY))


def resolve_mesh(package: str, directory: str, name: str) -> Path:
    """File of an ``ObjectOri``: ``<package path>/<directory>/<name>``.

    An empty package means ``directory`` is a plain path. ``tradedctl`` is
    this package; other packages are found with rospkg (no master needed).
    Raises FileNotFoundError / ValueError with a message saying why.
    """
    if not name:
        raise ValueError("empty mesh name")
    if not package:
        root = Path(directory or ".")
    else:
        if package == MESH_PACKAGE:
            base = PACKAGE_ROOT
        else:
            try:
                import rospkg
                base = Path(rospkg.RosPack().get_path(package))
            except Exception as e:  # rospkg missing or package unknown
                raise FileNotFoundError(f"package {package!r} not found: {e}") from None
        root = base / directory
    path = root / name
    if not path.is_file():
        raise FileNotFoundError(f"mesh {path} does not exist")
    return path


def object_name_from_mesh(name: str) -> str:
    """``cup.obj`` -> ``cup`` (the catalogue name of a shipped mesh)."""
    return Path(name).stem


@lru_cache(maxsize=None)
def load_mesh(name: str):
    """trimesh.Trimesh of a catalogue object (cached; do not modify)."""
    import trimesh
    mesh = trimesh.load(str(spec(name).mesh_path), force="mesh", process=False)
    return mesh
