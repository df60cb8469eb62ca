"""Picture of the shadow rule (issue 12, README "Mesh assembly"): a simulated range scan of the
closed anchor meshed with `--keep-shadows` and by default (its unsampled holes closed), and a
room without ceiling whose top border stays open. Boundary edges in red.

    python bench/run.py --kinds range --methods circmesh     # makes bench/work/bench/range/
    python bench/shadow_figure.py [--binary target/release/circmesh]

Writes bench/results/shadows.png.
"""

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
WORK = ROOT / "bench" / "work" / "bench"


def open_room(spacing: float = 0.05, seed: int = 52) -> np.ndarray:
    """A 2 x 2 x 1 box open at the top: a jittered grid on the floor, a grid on the walls."""
    rng = np.random.default_rng(seed)
    n, m = int(2 / spacing), int(1 / spacing)
    i, k = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    floor = np.c_[(i.ravel() + rng.uniform(-0.15, 0.15, i.size)) * spacing,
                  (k.ravel() + rng.uniform(-0.15, 0.15, k.size)) * spacing, np.zeros(i.size)]
    a, z = np.meshgrid(np.arange(n) * spacing, np.arange(1, m + 1) * spacing, indexing="ij")
    a, z = a.ravel(), z.ravel()
    walls = [np.c_[a, 0 * a, z], np.c_[0 * a + 2, a, z], np.c_[2 - a, 0 * a + 2, z], np.c_[0 * a, 2 - a, z]]
    return np.vstack([floor, *walls])


def mesh(binary: str, cloud: Path, out: Path, extra: list[str]) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    subprocess.run([binary, "mesh", str(cloud), "-o", str(out), "-q", *extra], check=True)
    m = o3d.io.read_triangle_mesh(str(out))
    return np.asarray(m.vertices), np.asarray(m.triangles)


def panel(fig, pos: int, v: np.ndarray, t: np.ndarray, title: str, view: tuple[float, float]) -> None:
    from report import draw_mesh

    ax = fig.add_subplot(1, 3, pos, projection="3d")
    bnd = draw_mesh(ax, v, t, linewidth=1.6)
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_axis_off()
    ax.set_title(f"{title}\n{len(t)} faces, {len(bnd)} boundary edges", fontsize=8)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=str(ROOT / "target" / "release" / "circmesh"))
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "shadows.png"))
    args = ap.parse_args()
    anchor = WORK / "range" / "anchor.ply"
    if not anchor.exists():
        sys.exit(f"shadow_figure: {anchor} is missing (python bench/run.py --kinds range)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        room = tmp / "room.xyz"
        np.savetxt(room, open_room())
        fig = plt.figure(figsize=(11, 3.9), dpi=80)
        v, t = mesh(args.binary, anchor, tmp / "a.ply", ["--keep-shadows"])
        panel(fig, 1, v, t, "range scan of anchor, --keep-shadows", (20, 60))
        v, t = mesh(args.binary, anchor, tmp / "b.ply", [])
        panel(fig, 2, v, t, "same cloud, default: shadows closed", (20, 60))
        v, t = mesh(args.binary, room, tmp / "c.ply", [])
        panel(fig, 3, v, t, "room without ceiling, default: border kept", (50, 30))
        fig.tight_layout(rect=(0, 0, 1, 0.94))
        fig.savefig(args.out)
    print(f"shadow_figure: wrote {args.out}")


if __name__ == "__main__":
    main()
