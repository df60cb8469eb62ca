"""Reads a PLY with Open3D and writes, beside it, FILE.o3d: per vertex x, y, z, the normals
and the colours times 255 (Open3D reads uchar colours as value / 255), as little-endian f64
rows. Used by tests/it/io_attributes.rs to check circmesh's output with an independent
reader."""

import sys

import numpy as np
import open3d as o3d

path = sys.argv[1]
cloud = o3d.io.read_point_cloud(path)
assert cloud.has_normals() and cloud.has_colors(), path
rows = np.column_stack(
    [
        np.asarray(cloud.points),
        np.asarray(cloud.normals),
        np.asarray(cloud.colors) * 255.0,
    ]
)
np.ascontiguousarray(rows, dtype="<f8").tofile(path + ".o3d")
