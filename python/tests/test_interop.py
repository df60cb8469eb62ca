"""The Open3D and trimesh helpers, on the real packages where they are installed
(scripts/test-all runs this file in the project venv, which has Open3D); where a package is
missing, its helper must say which package to install."""

from __future__ import annotations

import importlib.util

import circmesh
import numpy as np
import pytest

HAS_O3D = importlib.util.find_spec("open3d") is not None
HAS_TRIMESH = importlib.util.find_spec("trimesh") is not None


@pytest.mark.skipif(not HAS_O3D, reason="open3d not installed here")
def test_open3d_round_trip(kitten, kitten_cli_faces):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kitten.astype(np.float64)))
    pts = circmesh.from_open3d(pcd)
    assert pts.shape == (5210, 3) and pts.dtype == np.float64
    faces = circmesh.mesh(pts, backend="cpu")
    np.testing.assert_array_equal(faces, kitten_cli_faces)
    m = circmesh.to_open3d(pts, faces)
    assert isinstance(m, o3d.geometry.TriangleMesh)
    np.testing.assert_array_equal(np.asarray(m.triangles), faces)
    np.testing.assert_array_equal(np.asarray(m.vertices), pts)
    assert m.has_vertex_normals() and m.is_edge_manifold() and m.is_vertex_manifold()
    # a TriangleMesh's vertices are accepted as a cloud too
    np.testing.assert_array_equal(circmesh.from_open3d(m), pts)
    with pytest.raises(TypeError, match="expected an open3d PointCloud"):
        circmesh.from_open3d(faces)


@pytest.mark.skipif(HAS_O3D, reason="open3d installed here")
def test_open3d_helper_names_the_missing_package(kitten):
    with pytest.raises(ImportError, match=r"needs open3d \(pip install open3d\)"):
        circmesh.to_open3d(kitten, np.zeros((1, 3), dtype=np.uint32))


@pytest.mark.skipif(not HAS_TRIMESH, reason="trimesh not installed here")
def test_trimesh_round_trip(kitten):
    import trimesh

    pts = kitten.astype(np.float64)
    faces = circmesh.mesh(circmesh.from_trimesh(trimesh.PointCloud(pts)), backend="cpu")
    m = circmesh.to_trimesh(pts, faces)
    np.testing.assert_array_equal(m.faces, faces)
    np.testing.assert_array_equal(m.vertices, pts)
    assert m.is_winding_consistent


@pytest.mark.skipif(HAS_TRIMESH, reason="trimesh installed here")
def test_trimesh_helper_names_the_missing_package(kitten):
    with pytest.raises(ImportError, match=r"needs trimesh \(pip install trimesh\)"):
        circmesh.to_trimesh(kitten, np.zeros((1, 3), dtype=np.uint32))
