"""Writes point clouds with per-point attributes using independent tools (laspy + lazrs,
pye57, Open3D, NumPy's savetxt) into OUT_DIR and, beside each FILE, what the writing tool
reads back: FILE.f64 (x/y/z rows, little-endian f64), FILE.names (one `name type` line per
attribute, in the order circmesh must give them; type as PLY names it) and FILE.values (the
attribute values as little-endian f64 rows, in that order). Used by tests/it/io_attributes.rs."""

import sys
import uuid
from pathlib import Path

import laspy
import numpy as np
import open3d as o3d
import pye57
from pye57 import libe57

PLY_TYPES = {
    "int8": "char",
    "uint8": "uchar",
    "int16": "short",
    "uint16": "ushort",
    "int32": "int",
    "uint32": "uint",
    "float32": "float",
    "float64": "double",
}


def sheet(n_side, seed, origin=(512_345.0, 4_123_456.0)):
    """A wavy sheet of about 0.5 m spacing at UTM-like coordinates, jittered."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(n_side) * 0.5, np.arange(n_side) * 0.5, indexing="ij")
    u = u.ravel() + rng.uniform(0, 0.137, u.size)
    v = v.ravel() + rng.uniform(0, 0.113, v.size)
    z = 100.0 + 1.3 * np.sin(u * 0.31) * np.cos(v * 0.27)
    return np.column_stack([origin[0] + u, origin[1] + v, z])


def save(path, xyz, attrs):
    """attrs: (name, PLY type, values) in circmesh's order."""
    np.ascontiguousarray(xyz, dtype="<f8").tofile(str(path) + ".f64")
    Path(str(path) + ".names").write_text("".join(f"{n} {t}\n" for n, t, _ in attrs))
    cols = [np.asarray(v, dtype="<f8") for _, _, v in attrs]
    np.ascontiguousarray(np.column_stack(cols), dtype="<f8").tofile(
        str(path) + ".values"
    )


def extra_dims(rng, n):
    """Extra bytes (LAS 1.4 Extra Bytes VLR) of every kind circmesh reads: plain uint8,
    int16 and float64, a scaled and offset int32, a scaled three-element int16 array."""
    return [
        (laspy.ExtraBytesParams("quality", "uint8"), rng.integers(0, 256, n)),
        (laspy.ExtraBytesParams("height_cm", "int16"), rng.integers(-32768, 32768, n)),
        (laspy.ExtraBytesParams("reflectance", "float64"), rng.normal(0, 1e3, n)),
        (
            laspy.ExtraBytesParams(
                "temperature",
                "int32",
                scales=np.array([0.01]),
                offsets=np.array([20.0]),
            ),
            np.round(rng.uniform(-40, 60, n), 2),
        ),
        (
            laspy.ExtraBytesParams(
                "tilt",
                "3i2",
                scales=np.array([0.001, 0.002, 0.004]),
                offsets=np.array([0.0, 1.0, -2.0]),
            ),
            rng.integers(-5000, 5000, (n, 3)) * np.array([0.001, 0.002, 0.004])
            + np.array([0.0, 1.0, -2.0]),
        ),
    ]


def read_back_dims(back):
    """(name, PLY type, values) of every dimension laspy reads back, beyond X/Y/Z: array
    dimensions as NAME_0.., scaled ones as double (laspy's scaled values)."""
    attrs = []
    for name in back.point_format.dimension_names:
        if name in ("X", "Y", "Z"):
            continue
        info = back.point_format.dimension_by_name(name)
        values = np.asarray(back[name]).astype("f8")
        base = np.dtype(info.dtype).base if info.dtype is not None else np.dtype("u1")
        scaled = getattr(info, "scales", None) is not None
        ply = "double" if scaled or base.itemsize == 8 else PLY_TYPES[base.name]
        if values.ndim == 2:
            attrs.extend(
                (f"{name}_{k}", ply, values[:, k]) for k in range(values.shape[1])
            )
        else:
            attrs.append((name, ply, values))
    return attrs


def write_las(path, pts, version, fmt, seed, extra=False):
    rng = np.random.default_rng(seed)
    n = len(pts)
    header = laspy.LasHeader(point_format=fmt, version=version)
    extras = extra_dims(rng, n) if extra else []
    header.add_extra_dims([p for p, _ in extras])
    header.scales = np.array([0.01, 0.01, 0.001])
    header.offsets = np.array([512_000.0, 4_123_000.0, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    dims = set(las.point_format.dimension_names)
    las.intensity = rng.integers(0, 65536, n)
    las.return_number = rng.integers(1, 4, n)
    las.number_of_returns = rng.integers(1, 4, n)
    las.classification = rng.integers(0, 19, n)
    las.user_data = rng.integers(0, 256, n)
    las.point_source_id = rng.integers(0, 65536, n)
    las.scan_direction_flag = rng.integers(0, 2, n)
    las.edge_of_flight_line = rng.integers(0, 2, n)
    las.synthetic = rng.integers(0, 2, n)
    las.key_point = rng.integers(0, 2, n)
    las.withheld = rng.integers(0, 2, n)
    if "overlap" in dims:
        las.overlap = rng.integers(0, 2, n)
        las.scanner_channel = rng.integers(0, 4, n)
        las.scan_angle = rng.integers(-15000, 15000, n)
    else:
        las.scan_angle_rank = rng.integers(-90, 91, n)
    if "gps_time" in dims:
        las.gps_time = 1.5e8 + rng.uniform(0, 1e4, n)
    for c in ("red", "green", "blue", "nir"):
        if c in dims:
            setattr(las, c, rng.integers(0, 65536, n))
    for params, values in extras:
        las[params.name] = values
    las.write(str(path))
    back = laspy.read(str(path))
    save(path, np.column_stack([back.x, back.y, back.z]), read_back_dims(back))


def write_e57(path, pts, seed):
    """Two scans with colours and intensity, each posed; what pye57 reads back, posed."""
    rng = np.random.default_rng(seed)
    half = len(pts) // 2
    e = pye57.E57(str(path), mode="w")
    t = np.array([512_340.0, 4_123_450.0, 99.0])
    for part in (pts[:half], pts[half:]):
        local = part - t
        n = len(part)
        e.write_scan_raw(
            {
                "cartesianX": local[:, 0],
                "cartesianY": local[:, 1],
                "cartesianZ": local[:, 2],
                "colorRed": rng.integers(0, 256, n).astype(np.uint8),
                "colorGreen": rng.integers(0, 256, n).astype(np.uint8),
                "colorBlue": rng.integers(0, 256, n).astype(np.uint8),
                "intensity": rng.uniform(0, 1, n).astype(np.float32),
            },
            rotation=np.array([1.0, 0.0, 0.0, 0.0]),
            translation=t,
        )
    e.close()
    back = pye57.E57(str(path))
    xyz, cols = (
        [],
        {k: [] for k in ("colorRed", "colorGreen", "colorBlue", "intensity")},
    )
    for k in range(back.scan_count):
        d = back.read_scan(
            k, transform=True, colors=True, intensity=True, ignore_missing_fields=True
        )
        xyz.append(np.column_stack([d["cartesianX"], d["cartesianY"], d["cartesianZ"]]))
        for c, parts in cols.items():
            parts.append(d[c])
    attrs = [
        ("red", "uchar", np.concatenate(cols["colorRed"])),
        ("green", "uchar", np.concatenate(cols["colorGreen"])),
        ("blue", "uchar", np.concatenate(cols["colorBlue"])),
        ("intensity", "float", np.concatenate(cols["intensity"])),
    ]
    save(path, np.vstack(xyz), attrs)


# The E57 per-point fields pye57's `write_scan_raw` cannot write (it writes coordinates,
# intensity, colours, row/column and the Cartesian invalid state), with the numpy type of
# their buffer; the fixture writes them through pye57's own libE57Format bindings.
E57_MORE_FIELDS = {
    "isIntensityInvalid": "B",
    "isColorInvalid": "B",
    "returnIndex": "H",
    "returnCount": "H",
    "timeStamp": "d",
    "isTimeStampInvalid": "B",
}
# (circmesh's name, E57 field, its invalid flag) in circmesh's order
E57_ATTRIBUTES = [
    ("red", "colorRed", "isColorInvalid"),
    ("green", "colorGreen", "isColorInvalid"),
    ("blue", "colorBlue", "isColorInvalid"),
    ("intensity", "intensity", "isIntensityInvalid"),
    ("row_index", "rowIndex", None),
    ("column_index", "columnIndex", None),
    ("return_index", "returnIndex", None),
    ("return_count", "returnCount", None),
    ("time_stamp", "timeStamp", "isTimeStampInvalid"),
]


def e57_scan(e, data, proto_nodes, q, t):
    """One scan through libE57Format's node API (as pye57's write_scan_raw does)."""
    imf = e.image_file
    scan = libe57.StructureNode(imf)
    scan.set("guid", libe57.StringNode(imf, f"{{{uuid.uuid4()}}}"))
    pose = libe57.StructureNode(imf)
    rotation = libe57.StructureNode(imf)
    for k, name in enumerate("wxyz"):
        rotation.set(name, libe57.FloatNode(imf, float(q[k])))
    translation = libe57.StructureNode(imf)
    for k, name in enumerate("xyz"):
        translation.set(name, libe57.FloatNode(imf, float(t[k])))
    pose.set("rotation", rotation)
    pose.set("translation", translation)
    scan.set("pose", pose)
    proto = libe57.StructureNode(imf)
    for name, node in proto_nodes:
        proto.set(name, node)
    points = libe57.CompressedVectorNode(imf, proto, libe57.VectorNode(imf, True))
    scan.set("points", points)
    e.data3d.append(scan)
    n = len(data["cartesianX"])
    buffers = libe57.VectorSourceDestBuffer()
    for name, _ in proto_nodes:
        buffers.append(libe57.SourceDestBuffer(imf, name, data[name], n, True, True))
    writer = points.writer(buffers)
    writer.write(n)
    writer.close()


def write_e57_fields(path, pts, seed):
    """Two posed scans with every per-point field the e57 crate reads: intensity, colours,
    row/column, return index/count and time stamps, each with its invalid flag where E57 has
    one, and invalid records; integer intensity, a double time stamp in the first scan and a
    scaled-integer one in the second. Truth: what pye57 reads back (posed coordinates from
    `read_scan`, the fields from `read_scan_raw`), invalid records left out, 0 where a flag
    marks a value invalid."""
    rng = np.random.default_rng(seed)
    poses = [
        (
            np.array([0.9238795325112867, 0.0, 0.0, 0.3826834323650898]),
            np.array([512_345.25, 4_123_456.5, 100.125]),
        ),
        (np.array([1.0, 0.0, 0.0, 0.0]), np.array([512_340.0, 4_123_450.0, 99.0])),
    ]
    e = pye57.E57(str(path), mode="w")
    imf = e.image_file
    for k, part in enumerate(np.array_split(pts, 2)):
        n = len(part)
        q, t = poses[k]
        local = part - t
        if k == 0:  # R^T (p - t) for the rotation about z by 45 degrees
            c, s_ = np.cos(np.pi / 4), np.sin(np.pi / 4)
            local = local @ np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        state = np.zeros(n, dtype="b")
        state[5::41] = 2
        width = 24 if k == 0 else 1
        data = {
            "cartesianX": np.where(state == 2, 0.0, local[:, 0]),
            "cartesianY": np.where(state == 2, 0.0, local[:, 1]),
            "cartesianZ": np.where(state == 2, 0.0, local[:, 2]),
            "cartesianInvalidState": state,
            "intensity": rng.integers(0, 4096, n).astype("H"),
            "isIntensityInvalid": (rng.random(n) < 0.1).astype("B"),
            "colorRed": rng.integers(0, 256, n).astype("B"),
            "colorGreen": rng.integers(0, 256, n).astype("B"),
            "colorBlue": rng.integers(0, 256, n).astype("B"),
            "isColorInvalid": (rng.random(n) < 0.1).astype("B"),
            "rowIndex": (np.arange(n) // width).astype("H"),
            "columnIndex": (np.arange(n) % width).astype("H"),
            "returnIndex": rng.integers(0, 4, n).astype("H"),
            "returnCount": rng.integers(1, 5, n).astype("H"),
            "isTimeStampInvalid": (rng.random(n) < 0.1).astype("B"),
        }
        if k == 0:
            data["timeStamp"] = rng.uniform(0, 3600, n)
            stamp = libe57.FloatNode(imf, 0.0, libe57.E57_DOUBLE, 0.0, 3600.0)
        else:  # microseconds after 1000 s, as a scaled integer
            data["timeStamp"] = 1000.0 + rng.integers(0, 10**9, n) * 1e-6
            stamp = libe57.ScaledIntegerNode(imf, 0, 0, 10**9, 1e-6, 1000.0)

        def int_node(lo, hi):
            return libe57.IntegerNode(imf, lo, lo, hi)

        nodes = [
            (f"cartesian{c}", libe57.FloatNode(imf, 0.0, libe57.E57_DOUBLE))
            for c in "XYZ"
        ] + [
            ("cartesianInvalidState", int_node(0, 2)),
            ("intensity", int_node(0, 4095)),
            ("isIntensityInvalid", int_node(0, 1)),
            ("colorRed", int_node(0, 255)),
            ("colorGreen", int_node(0, 255)),
            ("colorBlue", int_node(0, 255)),
            ("isColorInvalid", int_node(0, 1)),
            ("rowIndex", int_node(0, int(data["rowIndex"].max()))),
            ("columnIndex", int_node(0, int(data["columnIndex"].max()))),
            ("returnIndex", int_node(0, 3)),
            ("returnCount", int_node(0, 4)),
            ("timeStamp", stamp),
            ("isTimeStampInvalid", int_node(0, 1)),
        ]
        e57_scan(e, data, nodes, q, t)
    e.close()
    pye57.e57.SUPPORTED_POINT_FIELDS.update(E57_MORE_FIELDS)
    back = pye57.E57(str(path))
    xyz, rows = [], []
    for k in range(back.scan_count):
        d = back.read_scan(k, transform=True, ignore_missing_fields=True)
        xyz.append(np.column_stack([d["cartesianX"], d["cartesianY"], d["cartesianZ"]]))
        raw = back.read_scan_raw(k)
        valid = raw["cartesianInvalidState"] == 0
        cols = []
        for _, field, flag in E57_ATTRIBUTES:
            v = raw[field].astype("f8")
            if flag is not None:
                v = np.where(raw[flag] != 0, 0.0, v)
            cols.append(v[valid])
        rows.append(np.column_stack(cols))
        assert len(xyz[-1]) == valid.sum()
    rows = np.vstack(rows)
    # the type of each declared integer range (the widest over both scans): uchar colours,
    # ushort intensity (0..4095) and rows (the second scan's pass 255), uchar columns (0..23)
    # and return index/count; double time stamps (a double and a scaled integer)
    types = ["uchar"] * 3 + ["ushort"] * 2 + ["uchar"] * 3 + ["double"]
    attrs = [
        (name, ty, rows[:, k])
        for k, ((name, _, _), ty) in enumerate(zip(E57_ATTRIBUTES, types))
    ]
    save(path, np.vstack(xyz), attrs)


def open3d_cloud(pts, seed):
    rng = np.random.default_rng(seed)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    cloud.colors = o3d.utility.Vector3dVector(
        rng.integers(0, 256, (len(pts), 3)) / 255.0
    )
    normals = rng.normal(size=(len(pts), 3))
    cloud.normals = o3d.utility.Vector3dVector(
        normals / np.linalg.norm(normals, axis=1, keepdims=True)
    )
    return cloud


def o3d_attrs(back, normal_names, normal_type):
    rgb = np.rint(np.asarray(back.colors) * 255.0)
    normals = np.asarray(back.normals)
    return [(n, normal_type, normals[:, k]) for k, n in enumerate(normal_names)] + [
        (c, "uchar", rgb[:, k]) for k, c in enumerate(("red", "green", "blue"))
    ]


def write_open3d(out):
    # PLY: double x/y/z, double nx/ny/nz, uchar red/green/blue, as Open3D writes them
    pts = sheet(24, 21, origin=(0.0, 0.0))
    ply = out / "o3d.ply"
    assert o3d.io.write_point_cloud(str(ply), open3d_cloud(pts, 22))
    back = o3d.io.read_point_cloud(str(ply))
    save(ply, np.asarray(back.points), o3d_attrs(back, ("nx", "ny", "nz"), "double"))
    # PCD in its three encodings: float normals, a packed uint `rgb`
    for enc, kw in (
        ("ascii", {"write_ascii": True}),
        ("binary", {}),
        ("compressed", {"compressed": True}),
    ):
        path = out / f"o3d_{enc}.pcd"
        pts = sheet(24, 23, origin=(10.0, 20.0))
        assert o3d.io.write_point_cloud(str(path), open3d_cloud(pts, 24), **kw)
        back = o3d.io.read_point_cloud(str(path))
        names = ("normal_x", "normal_y", "normal_z")
        # ascii decimals are read as doubles (by Open3D too), binary floats as floats
        attrs = o3d_attrs(back, names, "double" if enc == "ascii" else "float")
        # circmesh's order is the file's: normals, then the colour channels
        save(path, np.asarray(back.points), attrs)
    # PTS: x y z intensity r g b (Open3D writes intensity 0)
    path = out / "o3d.pts"
    pts = sheet(24, 25, origin=(5.0, 5.0))
    assert o3d.io.write_point_cloud(str(path), open3d_cloud(pts, 26))
    rows = np.array(
        [[float(v) for v in ln.split()] for ln in path.read_text().splitlines()[1:]]
    )
    attrs = [("intensity", "double", rows[:, 3])] + [
        (c, "uchar", rows[:, 4 + k]) for k, c in enumerate(("red", "green", "blue"))
    ]
    save(path, rows[:, :3], attrs)


def write_obj(out, seed):
    """An OBJ mesh with vertex colours (`v x y z r g b`) written by Open3D. Open3D
    writes six significant digits and reads them back as floats; the truth is the text parsed
    by Python's float (checked against what Open3D reads back)."""
    rng = np.random.default_rng(seed)
    mesh = o3d.geometry.TriangleMesh()
    mesh.vertices = o3d.utility.Vector3dVector(sheet(24, seed, origin=(3.0, 4.0)))
    mesh.vertex_colors = o3d.utility.Vector3dVector(rng.random((24 * 24, 3)))
    # the grid's triangles (Open3D reads no OBJ without faces; circmesh meshes the vertices)
    i, j = np.meshgrid(np.arange(23), np.arange(23), indexing="ij")
    a = (i * 24 + j).ravel()
    tris = np.vstack(
        [np.column_stack([a, a + 24, a + 1]), np.column_stack([a + 1, a + 24, a + 25])]
    )
    mesh.triangles = o3d.utility.Vector3iVector(tris)
    path = out / "o3d.obj"
    assert o3d.io.write_triangle_mesh(str(path), mesh, write_vertex_normals=False)
    rows = np.array(
        [
            [float(v) for v in ln.split()[1:]]
            for ln in path.read_text().splitlines()
            if ln.startswith("v ")
        ]
    )
    # Open3D reads the vertices in another order (matched here by the nearest position) and
    # parses them into floats with tinyobjloader's own parser (within 1e-6 here)
    back = o3d.io.read_triangle_mesh(str(path))
    xyz, rgb = np.asarray(back.vertices), np.asarray(back.vertex_colors)
    assert len(xyz) == len(rows)
    for row in rows:
        k = np.argmin(np.linalg.norm(xyz - row[:3], axis=1))
        assert np.abs(xyz[k] - row[:3]).max() < 1e-4, row
        assert np.abs(rgb[k] - row[3:]).max() < 1e-6, (row, rgb[k])
    attrs = [
        (c, "double", rows[:, 3 + k]) for k, c in enumerate(("red", "green", "blue"))
    ]
    save(path, rows[:, :3], attrs)


def write_csv(out, seed):
    """CloudCompare-style `//X,Y,Z,R,G,B,Intensity` written by NumPy."""
    rng = np.random.default_rng(seed)
    pts = sheet(24, seed)
    rgb = rng.integers(0, 256, (len(pts), 3))
    intensity = rng.uniform(0, 1000, len(pts))
    path = out / "cc_attrs.csv"
    np.savetxt(
        path,
        np.column_stack([pts, rgb, intensity]),
        delimiter=",",
        header="X,Y,Z,R,G,B,Intensity",
        comments="//",
        fmt=["%.17g"] * 3 + ["%d"] * 3 + ["%.17g"],
    )
    attrs = [(c, "uchar", rgb[:, k]) for k, c in enumerate(("red", "green", "blue"))]
    save(path, pts, attrs + [("Intensity", "double", intensity)])


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_las(out / "attrs_v2_f3.las", sheet(24, 1), "1.2", 3, 2)
    write_las(out / "attrs_v4_f8.laz", sheet(24, 3), "1.4", 8, 4)
    write_las(out / "attrs_v4_f6.las", sheet(24, 5), "1.4", 6, 6)
    write_las(out / "extra_v4_f7.las", sheet(24, 11), "1.4", 7, 12, extra=True)
    write_las(out / "extra_v2_f1.laz", sheet(24, 13), "1.2", 1, 14, extra=True)
    write_e57(out / "attrs.e57", sheet(24, 7), 8)
    write_e57_fields(out / "fields.e57", sheet(24, 15), 16)
    write_open3d(out)
    write_obj(out, 17)
    write_csv(out, 9)


if __name__ == "__main__":
    main(sys.argv[1])
