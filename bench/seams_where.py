"""Where the extra boundary edges of a tiled run lie (issue 12, item 4): the boundary edges of
an in-memory mesh and of a streamed tiled mesh of the same cloud, binned by the distance of
the edge's midpoint to the nearest tile border (in mean point spacings), split into edges
that are boundary in both and edges only the tiled mesh leaves open, and for those whether
the edge joins two tiles and which tile's file holds its one face.

    python bench/seams_where.py CLOUD.ply MEMORY.ply STREAM_DIR

MEMORY.ply is `circmesh mesh CLOUD --tile-points 0`, STREAM_DIR a `--stream` run (its
manifest gives the tile boxes, its tile files which tile wrote each face).
"""

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from seams import read_faces


def read_points(path: Path) -> np.ndarray:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    nv = int(header.split("element vertex ")[1].split()[0])
    width = 8 if "property double x" in header else 4
    return np.frombuffer(data, dtype=f"<f{width}", count=nv * 3, offset=end).reshape(-1, 3)


def read_tile_faces(path: Path) -> np.ndarray:
    """Faces of a stream tile file in global indices (its vertices carry a `gid`)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    lines = header.splitlines()
    nv = int(header.split("element vertex ")[1].split()[0])
    nf = int(header.split("element face ")[1].split()[0])
    vprops, fprops, cur = [], [], None
    sizes = {"float": "f4", "double": "f8", "int": "i4", "uint": "u4", "uchar": "u1"}
    for ln in lines:
        if ln.startswith("element vertex"):
            cur = vprops
        elif ln.startswith("element face"):
            cur = fprops
        elif ln.startswith("property") and cur is not None:
            parts = ln.split()
            if parts[1] == "list":
                cur.append(("list", parts[2], parts[3], parts[4]))
            else:
                cur.append((parts[2], sizes[parts[1]]))
    vdt = np.dtype([(n, "<" + t) for n, t in vprops])
    verts = np.frombuffer(data, dtype=vdt, count=nv, offset=end)
    fields = []
    for p in fprops:
        if p[0] == "list":
            fields += [("n", "<" + sizes[p[1]]), ("v", "<" + sizes[p[2]], 3)]
        else:
            fields.append(p)
    fdt = np.dtype([(f[0], f[1] if f[1].startswith("<") else "<" + f[1], *f[2:]) for f in fields])
    faces = np.frombuffer(data, dtype=fdt, count=nf, offset=end + nv * vdt.itemsize)
    return verts["gid"].astype(np.int64)[faces["v"].astype(np.int64)]


def boundary_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected boundary edges (a < b) and the face index of each."""
    a = faces.reshape(-1)
    b = np.roll(faces, -1, axis=1).reshape(-1)
    key = np.minimum(a, b) * (1 << 32) + np.maximum(a, b)
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    one = cnt[inv] == 1
    return key[one], np.nonzero(one)[0] // 3


def spanning(keys: np.ndarray, ptile: np.ndarray, n: int) -> tuple[int, int]:
    """Boundary edges on chains (connected boundary edges) whose points lie in two or more
    tiles, and the number of such chains."""
    a, b = keys >> 32, keys & 0xFFFFFFFF
    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, label = connected_components(g, directed=False)
    comp = label[a]
    pairs = np.unique(np.stack([comp, ptile[a]], 1), axis=0)
    ntiles = np.bincount(pairs[:, 0], minlength=label.max() + 1)
    multi = ntiles[comp] >= 2
    return int(multi.sum()), len(np.unique(comp[multi]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cloud", type=Path)
    ap.add_argument("memory", type=Path)
    ap.add_argument("stream", type=Path)
    args = ap.parse_args()
    pts = read_points(args.cloud).astype(np.float64)
    spacing = float(np.mean(cKDTree(pts).query(pts, k=2)[0][:, 1]))
    man = json.loads((args.stream / "manifest.json").read_text())
    lo = np.array([t["min"] for t in man["tiles"]])
    hi = np.array([t["max"] for t in man["tiles"]])
    glo, ghi = lo.min(axis=0), hi.max(axis=0)
    tile_faces, face_tile = [], []
    for t in man["tiles"]:
        f = read_tile_faces(args.stream / t["file"])
        tile_faces.append(f)
        face_tile.append(np.full(len(f), t["id"]))
    tiled = np.concatenate(tile_faces)
    face_tile = np.concatenate(face_tile)
    memory = read_faces(args.memory)

    def tile_of(p: np.ndarray) -> np.ndarray:
        inside = ((p[:, None, :] >= lo[None] - 1e-9) & (p[:, None, :] <= hi[None] + 1e-9)).all(-1)
        return np.argmax(inside, axis=1)

    def border_distance(p: np.ndarray) -> np.ndarray:
        """Distance to the nearest face of the point's tile box that is not the cloud's."""
        t = tile_of(p)
        d = np.full(len(p), np.inf)
        for ax in range(3):
            for side, glob in ((lo, glo), (hi, ghi)):
                inner = np.abs(side[t, ax] - glob[ax]) > 1e-9
                d = np.where(inner, np.minimum(d, np.abs(p[:, ax] - side[t, ax])), d)
        return d / spacing

    ptile = tile_of(pts)
    bins = [0, 1, 2, 4, 8, np.inf]
    names = ["<1", "1-2", "2-4", "4-8", ">=8"]
    kt, ft = boundary_edges(tiled)
    km, _ = boundary_edges(memory)
    only = ~np.isin(kt, km)
    a, b = kt >> 32, kt & 0xFFFFFFFF
    mid = 0.5 * (pts[a] + pts[b])
    dist = border_distance(mid)
    cross = ptile[a] != ptile[b]
    owner = ptile[np.minimum(a, b)]
    in_owner = face_tile[ft] == owner
    am, bm = km >> 32, km & 0xFFFFFFFF
    dmem = border_distance(0.5 * (pts[am] + pts[bm]))
    print(f"spacing {spacing:.5g}; tiles {len(lo)}; boundary edges: memory {len(km)}, "
          f"tiled {len(kt)} ({int(only.sum())} not boundary in memory)")
    print("| distance to a tile border (spacings) | memory boundary | tiled boundary "
          "| tiled only | of these: edge joins two tiles | face written by the edge's owner tile |")
    print("|---|---:|---:|---:|---:|---:|")
    for lo_b, hi_b, nm in zip(bins[:-1], bins[1:], names):
        sel = (dist >= lo_b) & (dist < hi_b)
        selm = (dmem >= lo_b) & (dmem < hi_b)
        so = sel & only
        print(f"| {nm} | {int(selm.sum())} | {int(sel.sum())} | {int(so.sum())} "
              f"| {int((so & cross).sum())} | {int((so & in_owner).sum())} |")
    for name, keys in (("memory", km), ("tiled", kt)):
        e, c = spanning(keys, ptile, len(pts))
        print(f"{name}: {e} of {len(keys)} boundary edges lie on {c} boundary chains that run "
              "through two or more tiles")
    # the points of the in-memory faces the tiled mesh lacks: used by it at all?
    used = np.zeros(len(pts), bool)
    used[tiled.reshape(-1)] = True
    sm = np.sort(memory, axis=1)
    st = np.sort(tiled, axis=1)

    def code(f: np.ndarray) -> np.ndarray:
        return (f[:, 0] * (1 << 21) + f[:, 1]) * (1 << 21) + f[:, 2]

    lost = sm[~np.isin(code(sm), code(st))]
    dl = border_distance(pts[lost].mean(axis=1))
    print(f"in-memory faces missing from the tiled mesh: {len(lost)} "
          f"({int((dl < 4).sum())} within 4 spacings of a border); tiled faces not in memory: "
          f"{int((~np.isin(code(st), code(sm))).sum())}; points unused: memory "
          f"{len(pts) - len(np.unique(memory))}, tiled {int((~used).sum())}")


if __name__ == "__main__":
    main()
