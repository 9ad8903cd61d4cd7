"""Mesh files without normals are shaded smooth, as Mitsuba 3 does, unless face_normals is set."""

import numpy as np
from conftest import camera

from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.scene.shapes import icosphere, vertex_normals


def test_angle_weighted_vertex_normals():
    V, F = icosphere(2)
    N = vertex_normals(V, F)
    assert np.allclose(np.linalg.norm(N, axis=1), 1.0)
    assert np.max(np.linalg.norm(N - V, axis=1)) < 0.02  # nearly radial on an icosphere
    # Angle weights: a vertex's normal does not change when one of its faces is split in two.
    V2 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0]], float)
    a = vertex_normals(V2, np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3]]))[0]
    b = vertex_normals(V2, np.array([[0, 1, 4], [0, 4, 2], [0, 3, 1], [0, 2, 3]]))[0]
    assert np.allclose(a, b) and np.allclose(a, np.ones(3) / np.sqrt(3))


def test_ply_without_normals_is_smooth_unless_face_normals(tmp_path):
    import trimesh

    path = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=2).export(path)
    d = {"type": "scene", "sensor": camera([0, 0, 4], [0, 0, 0]), "ball": {"type": "ply", "filename": str(path)}}
    s = load_scene_dict(d)
    assert not s.tri_flat.any()
    d["ball"]["face_normals"] = True
    assert load_scene_dict(d).tri_flat.all()


def test_vertex_normals_are_mitsubas():
    """Mitsuba 3's own normals of the PLY it loads without normals (angle-weighted)."""
    import mitsuba as mi

    from nlnrc_style.scene.shapes import load_mesh_file

    mi.set_variant("scalar_rgb")
    m = mi.load_dict({"type": "ply", "filename": "configs/meshes/ico.ply"})
    ref = np.array(m.vertex_normals_buffer()).reshape(-1, 3)
    ours = load_mesh_file("configs/meshes/ico.ply", "x")
    assert np.array_equal(ours.F, np.array(m.faces_buffer()).reshape(-1, 3))
    assert np.abs(ours.N - ref).max() < 1e-6
