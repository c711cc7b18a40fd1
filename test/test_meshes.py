"""The shipped object meshes: sizes, frames, decompositions, and that the generator reproduces them."""
import numpy as np
import pytest
import trimesh

from tradedctl.scene import make_meshes
from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES, load_mesh, mesh_dir, resolve_mesh, spec


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_mesh_frame_size_and_catalogue(name):
    m = load_mesh(name)
    lo, hi = m.bounds
    assert abs(lo[2]) < 1e-6                                  # bottom face at z = 0
    c = 0.5 * (lo + hi)
    # the origin is the centre of the bottom face (handles/spouts make it off-centre in x)
    body_r = np.linalg.norm(np.asarray(m.vertices)[np.asarray(m.vertices)[:, 2] < 0.003][:, :2], axis=1)
    assert body_r.max() < 0.08
    assert np.allclose(m.extents, spec(name).extents, atol=0.002), (name, m.extents)
    assert 0.02 < m.extents.max() < 0.25                        # realistic object sizes
    assert resolve_mesh("tradedctl", "meshes", f"{name}.obj") == spec(name).mesh_path
    if spec(name).concave:
        text = (mesh_dir() / f"{name}_vhacd.obj").read_text().splitlines()
        assert sum(line.startswith("o ") for line in text) >= 3      # a decomposition, not one hull
        allv = np.array([[float(x) for x in line.split()[1:4]] for line in text if line.startswith("v ")])
        assert np.allclose(allv.min(0), lo, atol=0.01) and np.allclose(allv.max(0), hi, atol=0.01)


def test_sizes_are_the_papers_objects():
    ext = {n: np.asarray(spec(n).extents) for n in OBJECT_NAMES}
    assert 0.07 <= ext["cup"][1] <= 0.09 and 0.09 <= ext["cup"][2] <= 0.11     # a mug: 8 cm x 10 cm
    assert 0.14 <= ext["bowl"][0] <= 0.16                                      # a bowl: 15 cm
    for n in ("cube", "sphere"):                                              # fit the 4.6 cm gripper
        assert ext[n][:2].min() < 0.045
    colours = np.array([CATALOGUE[n].rgba[:3] for n in OBJECT_NAMES])
    d = np.linalg.norm(colours[:, None] - colours[None], axis=-1) + np.eye(len(colours))
    assert d.min() > 0.2                                                       # distinct colours


def test_generator_reproduces_the_shipped_meshes(tmp_path):
    make_meshes.main(["--out", str(tmp_path), "--no-vhacd"])
    for n in OBJECT_NAMES:
        a = trimesh.load(str(tmp_path / f"{n}.obj"), force="mesh", process=False)
        b = load_mesh(n)
        assert a.vertices.shape == b.vertices.shape and np.allclose(a.vertices, b.vertices, atol=1e-5), n
