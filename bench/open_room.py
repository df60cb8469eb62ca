"""A room without ceiling (issue 12, "openings stay open"): an open 4 x 3 x 2.5 m box (floor and
four walls, each a grid of 0.25 m cells) is the reference, 20,000 points uniform by area on it
the cloud. Each binary meshes it; the table gives its boundary edges (the top border is about
290 spacings long) and `circmesh eval`'s CD1 and F1 against the box.

    python bench/open_room.py BINARY [BINARY ...]     # e.g. a build of af3413a and target/release/circmesh
"""

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def grid(origin, u, v, nu: int, nv: int):
    """A rectangle origin + [0, 1] u + [0, 1] v as an nu x nv grid of triangle pairs."""
    o, u, v = (np.asarray(x, float) for x in (origin, u, v))
    verts = [o + u * i / nu + v * j / nv for i in range(nu + 1) for j in range(nv + 1)]
    faces = []
    for i in range(nu):
        for j in range(nv):
            a = i * (nv + 1) + j
            b = a + nv + 1
            faces += [[a, b, a + 1], [b, b + 1, a + 1]]
    return np.array(verts), np.array(faces)


def open_box(w: float = 4.0, d: float = 3.0, h: float = 2.5):
    sides = [((0, 0, 0), (w, 0, 0), (0, d, 0), 16, 12),
             ((0, 0, 0), (0, 0, h), (w, 0, 0), 10, 16),
             ((w, 0, 0), (0, 0, h), (0, d, 0), 10, 12),
             ((w, d, 0), (0, 0, h), (-w, 0, 0), 10, 16),
             ((0, d, 0), (0, 0, h), (0, -d, 0), 10, 12)]
    verts, faces, off = [], [], 0
    for side in sides:
        v, f = grid(*side)
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    return np.vstack(verts), np.vstack(faces)


def sample(verts: np.ndarray, faces: np.ndarray, n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tri = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = tri[rng.choice(len(faces), n, p=area / area.sum())]
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    return ((1 - r1)[:, None] * pick[:, 0] + (r1 * (1 - r2))[:, None] * pick[:, 1]
            + (r1 * r2)[:, None] * pick[:, 2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binaries", nargs="+")
    ap.add_argument("--points", type=int, default=20_000)
    args = ap.parse_args()
    verts, faces = open_box()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ref = tmp / "room.off"
        with ref.open("w") as f:
            f.write(f"OFF\n{len(verts)} {len(faces)} 0\n")
            f.writelines(f"{p[0]} {p[1]} {p[2]}\n" for p in verts)
            f.writelines(f"3 {t[0]} {t[1]} {t[2]}\n" for t in faces)
        cloud = tmp / "room.xyz"
        np.savetxt(cloud, sample(verts, faces, args.points))
        print("| binary | faces | boundary edges | CD1 | F1 |")
        print("|---|---:|---:|---:|---:|")
        for i, binary in enumerate(args.binaries):
            out = tmp / f"mesh{i}.ply"
            subprocess.run([binary, "mesh", str(cloud), "-o", str(out), "-q"], check=True)
            res = subprocess.run([binary, "eval", str(out), "--reference", str(ref), "--json"],
                                 check=True, capture_output=True, text=True)
            r = json.loads(res.stdout)
            m = r["mesh"]
            print(f"| {binary} | {m['faces']} | {m['boundary_edges']} | {r['cd1']:.4f} | {r['f1']:.4f} |")


if __name__ == "__main__":
    main()
