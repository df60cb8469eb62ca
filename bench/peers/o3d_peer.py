"""Open3D surface-reconstruction peers for the circmesh benchmark, one method per process.

Reads a point cloud (PLY/XYZ), estimates normals where the method needs them, reconstructs and
writes the mesh as binary PLY. run.py wraps this in /usr/bin/time, so wall seconds and peak RSS
include the interpreter, the Open3D import, reading and writing (as for circmesh and the CGAL
driver, which also read and write files). Prints a JSON line with inner timings to stdout.

    python bench/peers/o3d_peer.py bpa IN.ply OUT.ply
    python bench/peers/o3d_peer.py alpha IN.ply OUT.ply --alpha-frac 0.03
    python bench/peers/o3d_peer.py poisson IN.ply OUT.ply --depth 9

Normals: estimate_normals (30 nearest neighbours) followed by
orient_normals_consistent_tangent_plane(15), for both ball pivoting and Poisson.
Ball-pivoting radii: 1, 2 and 4 times the mean nearest-neighbour spacing of the cloud.
Alpha shapes: alpha = fraction of the bounding-box diagonal. Poisson: screened Poisson at the
given octree depth, no density trimming (its vertices are not input points).
"""

import argparse
import json
import sys
import time

import numpy as np
import open3d as o3d


def normals(pcd: o3d.geometry.PointCloud) -> None:
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=30))
    pcd.orient_normals_consistent_tangent_plane(15)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("method", choices=["bpa", "alpha", "poisson"])
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--alpha-frac", type=float, default=0.03, help="alpha / bbox diagonal")
    ap.add_argument("--depth", type=int, default=9, help="Poisson octree depth")
    args = ap.parse_args()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    t0 = time.perf_counter()
    pcd = o3d.io.read_point_cloud(args.input)
    n = len(pcd.points)
    if n == 0:
        sys.exit(f"o3d_peer: no points read from {args.input}")
    t_read = time.perf_counter()
    info: dict = {"points": n}
    if args.method == "bpa":
        normals(pcd)
        spacing = float(np.mean(pcd.compute_nearest_neighbor_distance()))
        radii = o3d.utility.DoubleVector([spacing, 2 * spacing, 4 * spacing])
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pcd, radii)
        info["spacing"] = spacing
    elif args.method == "alpha":
        diag = float(np.linalg.norm(pcd.get_max_bound() - pcd.get_min_bound()))
        alpha = args.alpha_frac * diag
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_alpha_shape(pcd, alpha)
        info["alpha"] = alpha
    else:
        normals(pcd)
        mesh, _densities = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=args.depth)
    t_rec = time.perf_counter()
    mesh.vertex_normals = o3d.utility.Vector3dVector()
    mesh.vertex_colors = o3d.utility.Vector3dVector()
    if not o3d.io.write_triangle_mesh(args.output, mesh, write_ascii=False, write_vertex_normals=False,
                                      write_vertex_colors=False):
        sys.exit(f"o3d_peer: cannot write {args.output}")
    info.update(faces=len(mesh.triangles), read_s=t_read - t0, reconstruct_s=t_rec - t_read,
                write_s=time.perf_counter() - t_rec)
    print(json.dumps(info))


if __name__ == "__main__":
    main()
