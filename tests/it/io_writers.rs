//! The writers: PLY (binary, `--ascii`), OBJ, OFF and STL (binary, `--ascii`), the format by
//! extension, all through the one mesh writer, in memory and out of core. Each output is read
//! back by independent readers (Open3D; plain Python / NumPy from the format's definition,
//! tests/python/read_meshes.py): the same triangles everywhere, the corners bit-identical to the
//! input points in every format but STL, which stores float32 and says how many it rounded.

use crate::common::python::run_script;
use circmesh::io::{read_mesh, write_mesh_as, MeshFormat};
use circmesh::mesh::Mesh;
use std::path::{Path, PathBuf};

/// A wavy sheet at UTM-like coordinates (no coordinate is an f32 value), as a double PLY.
fn utm_sheet(path: &Path, n_side: usize) -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    for i in 0..n_side {
        for j in 0..n_side {
            let u = i as f64 * 0.5 + 0.137 * ((j * 7 + i * 3) % 5) as f64 / 5.0;
            let v = j as f64 * 0.5 + 0.113 * ((i * 11 + j) % 7) as f64 / 7.0;
            let z = 100.0 + 1.3 * (u * 0.31).sin() * (v * 0.27).cos();
            pts.push([512_345.0 + u, 4_123_456.0 + v, z]);
        }
    }
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\n\
         property double y\nproperty double z\nend_header\n",
        pts.len()
    )
    .into_bytes();
    pts.iter()
        .flatten()
        .for_each(|c| out.extend(c.to_le_bytes()));
    std::fs::write(path, out).unwrap();
    pts
}

fn f64_rows(path: PathBuf) -> Vec<[f64; 9]> {
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes
        .chunks_exact(72)
        .map(|r| {
            std::array::from_fn(|i| f64::from_le_bytes(r[8 * i..8 * i + 8].try_into().unwrap()))
        })
        .collect()
}

fn beside(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// The triangle corners of `mesh`, as the independent readers give them.
fn corners(mesh: &Mesh, f32_only: bool) -> Vec<[f64; 9]> {
    let c = |v: f64| if f32_only { v as f32 as f64 } else { v };
    mesh.faces
        .iter()
        .map(|f| std::array::from_fn(|i| c(mesh.vertices[f[i / 3] as usize][i % 3])))
        .collect()
}

fn same_bits(name: &str, got: &[[f64; 9]], want: &[[f64; 9]]) {
    assert_eq!(got.len(), want.len(), "{name}: triangles");
    let differ = got
        .iter()
        .zip(want)
        .filter(|(a, b)| a.map(f64::to_bits) != b.map(f64::to_bits))
        .count();
    assert_eq!(
        differ,
        0,
        "{name}: {differ} of {} triangles differ",
        want.len()
    );
}

fn close_in_f32(name: &str, got: &[[f64; 9]], want: &[[f64; 9]]) {
    assert_eq!(got.len(), want.len(), "{name}: triangles");
    let far = got
        .iter()
        .zip(want)
        .filter(|(a, b)| {
            a.iter()
                .zip(b.iter())
                .any(|(x, y)| (x - y).abs() > 2.0 * f32::EPSILON as f64 * y.abs())
        })
        .count();
    assert_eq!(
        far,
        0,
        "{name}: {far} of {} triangles elsewhere",
        want.len()
    );
}

/// Meshes `input` into every format (`extra` options: in memory or out of core) and checks
/// each output against the independent readers. Returns the stderr of the STL run.
fn check_every_format(input: &Path, pts: &[[f64; 3]], extra: &[&str]) -> Option<String> {
    let dir = input
        .parent()
        .unwrap()
        .join(extra.join("_").replace('-', ""));
    std::fs::create_dir_all(&dir).unwrap();
    let outputs: Vec<(&str, bool)> = vec![
        ("out.ply", false),
        ("ascii.ply", true),
        ("out.obj", false),
        ("out.off", false),
        ("out.stl", false),
        ("ascii.stl", true),
    ];
    let mut stl_stderr = String::new();
    let mut paths = Vec::new();
    for (name, ascii) in &outputs {
        let out = dir.join(name);
        let mut args = extra.to_vec();
        if *ascii {
            args.push("--ascii");
        }
        // not quiet: the STL warning is a note
        args.retain(|a| *a != "-q");
        let r = crate::common::cli::command()
            .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
            .args(["--backend", "cpu"])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr).to_string();
        assert!(r.status.success(), "{name}: {err}");
        if *name == "out.stl" {
            stl_stderr = err;
        }
        paths.push(out);
    }
    // circmesh's own read of its binary PLY: the input points, in input order
    let mesh = read_mesh(&paths[0]).unwrap();
    assert_eq!(
        mesh.vertices, pts,
        "binary PLY vertices are the input points"
    );
    assert!(!mesh.faces.is_empty());
    let refs: Vec<&Path> = paths.iter().map(|p| p.as_path()).collect();
    if !run_script("read_meshes.py", &refs) {
        return None;
    }
    let exact = corners(&mesh, false);
    let rounded = corners(&mesh, true);
    for (path, (name, _)) in paths.iter().zip(&outputs) {
        let counts: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(beside(path, ".o3d.json")).unwrap())
                .unwrap();
        assert_eq!(
            counts["triangles"],
            mesh.faces.len(),
            "{name}: Open3D's triangles"
        );
        let o3d = f64_rows(beside(path, ".o3d.corners"));
        match *name {
            // Open3D reads PLY doubles as doubles
            "out.ply" | "ascii.ply" => same_bits(name, &o3d, &exact),
            // Open3D parses OBJ/OFF decimals into float32 (not always correctly rounded):
            // the same triangles to float precision, then the exact parse below
            "out.obj" | "out.off" => close_in_f32(name, &o3d, &exact),
            _ => {
                // STL: float32 corners, whichever reader
                same_bits(name, &o3d, &rounded);
                same_bits(name, &f64_rows(beside(path, ".py.corners")), &rounded);
            }
        }
        if matches!(*name, "ascii.ply" | "out.obj" | "out.off") {
            same_bits(name, &f64_rows(beside(path, ".py.corners")), &exact);
        }
    }
    Some(stl_stderr)
}

#[test]
fn every_output_format_reads_back_exactly_in_memory_and_out_of_core() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("utm.ply");
    let pts = utm_sheet(&input, 30);
    for extra in [
        vec!["--tile-points", "0"],
        vec!["--tile-points", "300", "--spill-above", "0"],
    ] {
        let Some(stl_err) = check_every_format(&input, &pts, &extra) else {
            return;
        };
        // STL rounds the points with a coordinate that is not an f32 value, and says so
        let n = pts.len();
        let moved = pts
            .iter()
            .filter(|p| p.iter().any(|&c| c as f32 as f64 != c))
            .count();
        assert!(moved > n / 2, "a sheet of mostly unrounded points: {moved}");
        assert!(
            stl_err.contains(&format!("{moved} of {n} vertices are rounded")),
            "{extra:?}: {stl_err}"
        );
    }
}

#[test]
fn a_float_cloud_in_stl_is_exact_and_quiet() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("kitten.stl");
    let kitten = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let r = crate::common::cli::command()
        .args([
            "mesh",
            kitten.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(!err.contains("rounded"), "{err}");
    // 84-byte header, 50 bytes a facet
    let bytes = std::fs::read(&out).unwrap();
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    assert!(n > 0);
    assert_eq!(bytes.len(), 84 + 50 * n);
}

#[test]
fn stl_facets_carry_unit_normals_of_their_winding() {
    let mesh = Mesh {
        vertices: vec![
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [0.0, 2.0, 0.0],
            [1.0, 1.0, 0.0],
        ],
        // counter-clockwise seen from +z, then a degenerate (collinear) one
        faces: vec![[0, 1, 2], [0, 3, 3]],
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.stl");
    write_mesh_as(&out, &mesh, MeshFormat::Stl).unwrap();
    let b = std::fs::read(&out).unwrap();
    assert!(
        !b.starts_with(b"solid"),
        "binary STL must not look like ASCII"
    );
    let f = |off: usize| f32::from_le_bytes(b[off..off + 4].try_into().unwrap());
    assert_eq!([f(84), f(88), f(92)], [0.0, 0.0, 1.0]);
    assert_eq!([f(134), f(138), f(142)], [0.0, 0.0, 0.0]);
    // the second corner of the first facet
    assert_eq!([f(108), f(112), f(116)], [2.0, 0.0, 0.0]);
    let ascii = dir.path().join("a.stl");
    write_mesh_as(&ascii, &mesh, MeshFormat::StlAscii).unwrap();
    let text = std::fs::read_to_string(&ascii).unwrap();
    assert!(
        text.starts_with("solid circmesh\nfacet normal 0 0 1\n"),
        "{text}"
    );
    assert_eq!(text.matches("endfacet").count(), 2);
    assert!(text.ends_with("endsolid circmesh\n"));
}

#[test]
fn circmesh_reads_its_own_text_outputs_back_exactly() {
    // OFF and ASCII PLY (read by circmesh as inputs): bits that float32 would drop survive
    let vertices: Vec<[f64; 3]> = (0..4)
        .map(|k| [512_345.0 + k as f64 * 1e-9, 0.3 + k as f64 * 1e-13, 0.1])
        .collect();
    let mesh = Mesh {
        vertices: vertices.clone(),
        faces: vec![[0, 1, 2], [0, 2, 3]],
    };
    let dir = tempfile::tempdir().unwrap();
    for (name, format) in [("m.off", MeshFormat::Off), ("m.ply", MeshFormat::PlyAscii)] {
        let out = dir.path().join(name);
        write_mesh_as(&out, &mesh, format).unwrap();
        let back = read_mesh(&out).unwrap();
        assert_eq!(back, mesh, "{name}");
    }
    let text = std::fs::read_to_string(dir.path().join("m.ply")).unwrap();
    assert!(text.contains("format ascii 1.0\n") && text.contains("property double x"));
}
