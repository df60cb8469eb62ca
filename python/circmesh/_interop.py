"""Open3D and trimesh conversions. Neither package is a dependency: each is imported only when
one of its helpers is called, and a missing one raises ImportError naming the package."""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np


def _require(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except ImportError as e:
        raise ImportError(f"circmesh: this helper needs {name} (pip install {name})") from e


def from_open3d(geometry: Any) -> np.ndarray:
    """The points of an Open3D PointCloud (or a TriangleMesh's vertices) as an (N, 3)
    float64 array for `circmesh.mesh` (a view of Open3D's buffer where Open3D allows it)."""
    o3d = _require("open3d")
    if isinstance(geometry, o3d.geometry.PointCloud):
        return np.asarray(geometry.points)
    if isinstance(geometry, o3d.geometry.TriangleMesh):
        return np.asarray(geometry.vertices)
    raise TypeError(f"expected an open3d PointCloud or TriangleMesh, got {type(geometry).__name__}")


def to_open3d(points: Any, faces: Any) -> Any:
    """An Open3D TriangleMesh of `points` and `faces` (as `circmesh.mesh` returns them), with
    vertex normals computed for shading."""
    o3d = _require("open3d")
    m = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(faces, dtype=np.int32)),
    )
    m.compute_vertex_normals()
    return m


def from_trimesh(geometry: Any) -> np.ndarray:
    """The points of a trimesh PointCloud (or a Trimesh's vertices) as an (N, 3) array."""
    trimesh = _require("trimesh")
    if isinstance(geometry, (trimesh.PointCloud, trimesh.Trimesh)):
        return np.asarray(geometry.vertices)
    raise TypeError(f"expected a trimesh PointCloud or Trimesh, got {type(geometry).__name__}")


def to_trimesh(points: Any, faces: Any) -> Any:
    """A trimesh.Trimesh of `points` and `faces`, vertices kept as given (process=False: no
    merging or reordering, so indices still match the input points)."""
    trimesh = _require("trimesh")
    return trimesh.Trimesh(vertices=np.asarray(points), faces=np.asarray(faces, dtype=np.int64), process=False)
