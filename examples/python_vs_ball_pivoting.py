"""circmesh next to Open3D's ball pivoting on the same cloud, rendered side by side to a PNG.

    python examples/python_vs_ball_pivoting.py [--out docs/img/python_vs_ball_pivoting.png]

Needs the circmesh package, Open3D and matplotlib (the project venv has the last two; see
README.md, "Python"). The cloud is examples/kitten.ply (5,210 points with normals, which ball
pivoting needs and circmesh ignores). Ball pivoting gets the usual radii: 1, 2 and 4 times
the mean nearest-neighbour spacing. Rendering is matplotlib's plot_trisurf (headless Agg).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import circmesh
import matplotlib.pyplot as plt
import numpy as np
import open3d as o3d

ROOT = Path(__file__).resolve().parent.parent


def panel(ax, pts: np.ndarray, faces: np.ndarray, title: str) -> None:
    # light from the upper left on each face, for shape without per-vertex colours
    a, b, c = (pts[faces[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    shade = 0.35 + 0.65 * np.abs(n @ np.array([-0.4, -0.5, 0.77]))
    surf = ax.plot_trisurf(pts[:, 0], pts[:, 1], pts[:, 2], triangles=faces, linewidth=0.05,
                           edgecolor=(0, 0, 0, 0.25), antialiased=True)
    surf.set_facecolor(plt.cm.Greys_r(0.15 + 0.7 * shade))
    ax.set_title(title, fontsize=10)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo, zoom=1.05)
    ax.view_init(elev=15, azim=-60)
    ax.set_axis_off()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cloud", type=Path, default=ROOT / "examples" / "kitten.ply")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "python_vs_ball_pivoting.png")
    args = ap.parse_args()
    pcd = o3d.io.read_point_cloud(str(args.cloud))
    pts = circmesh.from_open3d(pcd)

    faces, summary = circmesh.mesh(pts, return_summary=True)
    ours = circmesh.evaluate((pts, faces))

    spacing = float(np.mean(pcd.compute_nearest_neighbor_distance()))
    radii = o3d.utility.DoubleVector([spacing, 2 * spacing, 4 * spacing])
    bpa = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pcd, radii)
    bpa_faces = np.asarray(bpa.triangles)
    theirs = circmesh.evaluate((np.asarray(bpa.vertices), bpa_faces))

    def caption(name: str, m: dict) -> str:
        return (f"{name}: {m['faces']} faces\nboundary edges {m['boundary_edges_pct']:.2f}%, "
                f"non-manifold {m['non_manifold_edges_pct']:.2f}%\n"
                f"points used {m['vertices_used_pct']:.1f}%")

    fig = plt.figure(figsize=(9, 4.6), dpi=90)
    panel(fig.add_subplot(1, 2, 1, projection="3d"), pts, faces, caption("circmesh", ours))
    panel(fig.add_subplot(1, 2, 2, projection="3d"), np.asarray(bpa.vertices), bpa_faces,
          caption("Open3D ball pivoting", theirs))
    fig.suptitle(f"{args.cloud.name}: {len(pts)} points", fontsize=11)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"circmesh: {summary['summary']}")
    print(f"ball pivoting: {len(bpa_faces)} faces; wrote {args.out}")


if __name__ == "__main__":
    main()
