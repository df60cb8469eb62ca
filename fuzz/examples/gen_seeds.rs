//! Writes the small committed seed corpora under `fuzz/seeds/<target>/`:
//! `cargo run --example gen_seeds` (from `fuzz/`). Deterministic; rerunning rewrites the
//! same files.

use circmesh::model::onnx::{data_type, ModelProto, TensorProto};
use circmesh::model::{weights::expected_pe_freq, Model};
use prost::Message;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn put(target: &str, name: &str, bytes: &[u8]) {
    if target != "model_import" && target != "state_record" && !name.contains("-head-") {
        let ext = Path::new(name).extension().unwrap();
        let path = Path::new("seed").with_extension(ext);
        circmesh::io::read_input_from_bytes(bytes, &path, true)
            .unwrap_or_else(|e| panic!("seed {name} does not read: {e}"));
    }
    let dir = root().join("fuzz/seeds").join(target);
    fs::create_dir_all(&dir).unwrap();
    fs::write(dir.join(name), bytes).unwrap();
    println!("{target}/{name}: {} bytes", bytes.len());
}

/// Little scalar-type-aware PLY writer (vertex x/y/z [+ extra], optional face list).
fn ply(
    enc: &str,
    coord: &str,
    points: &[[f64; 3]],
    faces: &[Vec<u32>],
    extra: bool,
    faces_first: bool,
) -> Vec<u8> {
    let mut h = format!("ply\nformat {enc} 1.0\ncomment fuzz seed\n");
    let vert = {
        let mut s = format!("element vertex {}\n", points.len());
        for a in ["x", "y", "z"] {
            writeln!(s, "property {coord} {a}").unwrap();
        }
        if extra {
            s.push_str("property uchar red\nproperty list uchar int junk\n");
        }
        s
    };
    let face = if faces.is_empty() {
        String::new()
    } else {
        format!(
            "element face {}\nproperty list uchar int vertex_indices\n",
            faces.len()
        )
    };
    if faces_first {
        h += &face;
        h += &vert;
    } else {
        h += &vert;
        h += &face;
    }
    h += "end_header\n";
    let mut out = h.into_bytes();
    let be = enc == "binary_big_endian";
    let num = |out: &mut Vec<u8>, ty: &str, v: f64| {
        if enc == "ascii" {
            write!(ascii_writer(out), "{v} ").unwrap();
            return;
        }
        macro_rules! b {
            ($x:expr) => {
                if be {
                    out.extend_from_slice(&$x.to_be_bytes())
                } else {
                    out.extend_from_slice(&$x.to_le_bytes())
                }
            };
        }
        match ty {
            "float" => b!(v as f32),
            "double" => b!(v),
            "int" => b!(v as i32),
            "short" => b!(v as i16),
            "uchar" => b!(v as u8),
            _ => unreachable!(),
        }
    };
    let write_vertices = |out: &mut Vec<u8>| {
        for p in points {
            for &c in p {
                let c = if matches!(coord, "int" | "short") {
                    (c * 1000.0).round()
                } else {
                    c
                };
                num(out, coord, c);
            }
            if extra {
                num(out, "uchar", 7.0);
                num(out, "uchar", 2.0);
                num(out, "int", 1.0);
                num(out, "int", -1.0);
            }
            if enc == "ascii" {
                out.push(b'\n');
            }
        }
    };
    let write_faces = |out: &mut Vec<u8>| {
        for f in faces {
            num(out, "uchar", f.len() as f64);
            for &i in f {
                num(out, "int", i as f64);
            }
            if enc == "ascii" {
                out.push(b'\n');
            }
        }
    };
    if faces_first {
        write_faces(&mut out);
        write_vertices(&mut out);
    } else {
        write_vertices(&mut out);
        write_faces(&mut out);
    }
    out
}

/// `write!` into a byte vector holding ASCII.
fn ascii_writer(v: &mut Vec<u8>) -> impl std::fmt::Write + '_ {
    struct W<'a>(&'a mut Vec<u8>);
    impl std::fmt::Write for W<'_> {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            self.0.extend_from_slice(s.as_bytes());
            Ok(())
        }
    }
    W(v)
}

fn readers() {
    let kitten = circmesh::io::read_points(&root().join("examples/kitten.ply")).unwrap();
    // A few KB of the real scan; coordinates rounded so the text seeds stay short.
    let pts: Vec<[f64; 3]> = kitten.points[..40]
        .iter()
        .map(|p| p.map(|c| (c * 1e4).round() / 1e4))
        .collect();
    let tris: Vec<Vec<u32>> = (0..12u32).map(|i| vec![i, i + 1, i + 2]).collect();
    let quads: Vec<Vec<u32>> = vec![vec![0, 1, 2, 3], vec![4, 5, 6, 7, 8], vec![9, 10, 11]];
    // First 2 KB of the kitten file itself (header + 100 vertices, then cut mid-record).
    let raw = fs::read(root().join("examples/kitten.ply")).unwrap();
    put("ply", "kitten-head-2k.ply", &raw[..2048]);
    for (enc, tag) in [
        ("ascii", "ascii"),
        ("binary_little_endian", "le"),
        ("binary_big_endian", "be"),
    ] {
        put(
            "ply",
            &format!("{tag}-float.ply"),
            &ply(enc, "float", &pts, &[], false, false),
        );
        put(
            "ply",
            &format!("{tag}-double-faces.ply"),
            &ply(enc, "double", &pts[..16], &tris, false, false),
        );
        put(
            "ply",
            &format!("{tag}-int-extra-quads.ply"),
            &ply(enc, "int", &pts[..12], &quads, true, false),
        );
        put(
            "ply",
            &format!("{tag}-faces-first.ply"),
            &ply(enc, "short", &pts[..14], &tris[..4], false, true),
        );
    }
    put(
        "ply",
        // one record per line (the reader refuses records split over lines), CRLF, blank lines
        "ascii-crlf-records.ply",
        b"ply\r\nformat ascii 1.0\r\nobj_info x\r\nelement camera 1\r\nproperty float f\r\n\
          element vertex 3\r\nproperty float64 x\r\nproperty float32 y\r\nproperty int8 z\r\n\
          element face 1\r\nproperty list uint8 uint32 vertex_index\r\nend_header\r\n\
          1.5\r\n0 0 1\r\n\r\n1e3 -2.5e-1 3\r\n0 0 -1\r\n3 0 1 2\r\n",
    );

    let mut xyz = String::new();
    for (i, p) in pts.iter().enumerate() {
        match i % 4 {
            0 => writeln!(xyz, "{} {} {}", p[0], p[1], p[2]),
            1 => writeln!(xyz, "{},{},{}", p[0], p[1], p[2]),
            2 => writeln!(xyz, "{}\t{}\t{} 0.1 0.2 0.9 # normal", p[0], p[1], p[2]),
            _ => writeln!(xyz, "# comment\n\n{:e} {:e} {:e}", p[0], p[1], p[2]),
        }
        .unwrap();
    }
    put("xyz", "kitten-40.xyz", xyz.as_bytes());
    put(
        "xyz",
        "tiny.xyz",
        b"0 0 0\r\n1 0 0\n0 1 0 255 0 0\n1e-3,2.5E2,-inf\n",
    );

    let mut off = format!("OFF\n# kitten subset\n{} {} 0\n", 16, tris.len());
    for p in &pts[..16] {
        writeln!(off, "{} {} {}", p[0], p[1], p[2]).unwrap();
    }
    for t in &tris {
        writeln!(off, "3 {} {} {}", t[0], t[1], t[2]).unwrap();
    }
    put("off", "kitten-16.off", off.as_bytes());
    put(
        "off",
        "coff-counts-on-keyword-line.off",
        b"COFF 4 2 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n\
          0 0 1 9 9 9 9\n4 0 1 2 3 255 0 0\n3 3 2 1\n",
    );
    put(
        "off",
        "stnoff.off",
        b"STNOFF\n\n3 1 3\n0 0 0 0 0 1 0 0\n1 0 0 0 0 1 1 0\n0 1 0 0 0 1 0 1\n3 0 1 2\n",
    );

    let mut obj = String::from("# kitten subset\nmtllib k.mtl\no kitten\n");
    for p in &pts[..16] {
        writeln!(obj, "v {} {} {}", p[0], p[1], p[2]).unwrap();
    }
    obj += "vt 0 0\nvn 0 0 1\nusemtl m\ns off\n";
    for (i, t) in tris.iter().enumerate() {
        let [a, b, c] = [t[0] + 1, t[1] + 1, t[2] + 1];
        match i % 3 {
            0 => writeln!(obj, "f {a} {b} {c}"),
            1 => writeln!(obj, "f {a}/1 {b}/1/1 {c}//1"),
            _ => writeln!(obj, "f -3 -2 -1"),
        }
        .unwrap();
    }
    put("obj", "kitten-16.obj", obj.as_bytes());
    put(
        "obj",
        "tiny-polygons.obj",
        b"v 0 0 0\nv 1 0 0 1\nv 0 1 0 0.5 0.5 0.5\nv 1 1 0\r\nf 1 2 4 3\nl 1 2\nf -1 -2 -3\ng x\n",
    );
}

/// The test model (tests/data/random-model.onnx, 354 KB) shrunk to the smallest widths and
/// anchor grid the contract allows, so the seed is a valid model of a few KB.
fn model() {
    let bytes = fs::read(root().join("tests/data/random-model.onnx")).unwrap();
    let mut p = ModelProto::decode(&bytes[..]).unwrap();
    let meta = p
        .metadata_props
        .iter_mut()
        .find(|e| e.key == "circmesh.config")
        .unwrap();
    let mut cfg: serde_json::Value = serde_json::from_str(&meta.value).unwrap();
    let (levels, s, cells, c, beta, g) = (1usize, 1usize, 2usize, 2usize, 1usize, 2usize);
    cfg["pe_levels"] = levels.into();
    cfg["s"] = s.into();
    cfg["anchors"]["n_rho"] = 1.into();
    cfg["anchors"]["n_theta"] = 2.into();
    cfg["anchors"]["n_phi"] = 1.into();
    cfg["widths"] = serde_json::json!({"point": [c, c, c], "star_beta": beta, "global": [g, g]});
    cfg["training"] = serde_json::json!({"note": "fuzz seed"});
    meta.value = cfg.to_string();
    let meta_json = meta.value.clone();

    let pw = 3 + 6 * levels;
    let mut x = 1u32;
    let mut floats = |n: usize| -> Vec<f32> {
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(1664525).wrapping_add(1013904223);
                (x >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    };
    let graph = p.graph.as_mut().unwrap();
    // Reshape shape constants in node order: [0,0,C,beta], [0,-1], [0,T,S,3].
    let reshapes: Vec<String> = graph
        .node
        .iter()
        .filter(|n| n.op_type == "Reshape")
        .map(|n| n.input[1].clone())
        .collect();
    let shapes = [
        vec![0, 0, c as i64, beta as i64],
        vec![0, -1],
        vec![0, cells as i64, s as i64, 3],
    ];
    let mut use_raw = false;
    for t in &mut graph.initializer {
        if let Some(i) = reshapes.iter().position(|n| *n == t.name) {
            set_ints(t, &shapes[i]);
            continue;
        }
        if t.data_type != data_type::FLOAT {
            continue;
        }
        let shape: Vec<usize> = match t.name.as_str() {
            "pe.freq" => vec![3, 3 * levels],
            "point.0.w" => vec![pw, c],
            "point.1.w" | "point.2.w" => vec![c, c],
            "star.w" => vec![c, c * beta],
            "global.0.w" => vec![c * beta, g],
            "global.1.w" => vec![g, g],
            "head.logit.w" => vec![g, cells],
            "head.offset.w" => vec![g, cells * s * 3],
            "point.0.b" | "point.1.b" | "point.2.b" => vec![c],
            "star.b" => vec![c * beta],
            "global.0.b" | "global.1.b" => vec![g],
            "head.logit.b" => vec![cells],
            "head.offset.b" => vec![cells * s * 3],
            other => panic!("unexpected initializer {other}"),
        };
        let n = shape.iter().product();
        let v = if t.name == "pe.freq" {
            expected_pe_freq(levels)
        } else {
            floats(n)
        };
        t.dims = shape.iter().map(|&d| d as i64).collect();
        // Alternate between raw_data and float_data so both decode paths are seeded.
        use_raw = !use_raw;
        if use_raw {
            t.raw_data = v.iter().flat_map(|f| f.to_le_bytes()).collect();
            t.float_data.clear();
        } else {
            t.raw_data.clear();
            t.float_data = v;
        }
    }
    let out = p.encode_to_vec();
    let m = Model::from_bytes(&out, "seed").expect("the shrunk model must import");
    assert_eq!(m.config.n_cells(), cells);
    put("model_import", "tiny-model.onnx", &out);
    // The target also reads each input as the seed model's config JSON.
    put("model_import", "tiny-config.json", meta_json.as_bytes());
}

fn set_ints(t: &mut TensorProto, v: &[i64]) {
    t.dims = vec![v.len() as i64];
    if t.raw_data.is_empty() {
        t.int64_data = v.to_vec();
    } else {
        t.raw_data = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    }
}

/// Small valid `--resume` records of both kinds (a fan of four triangles, one carried).
fn state_records() {
    use circmesh::mesh::{Candidate, SoupTriangle};
    use circmesh::tiling::checkpoint::{Carried, DetectedTile, FinalRecord};
    use circmesh::tiling::fragments::FragOp;
    let coords: Vec<(u32, [f64; 3])> = (0..5u32)
        .map(|i| (i * 3, [i as f64, (i * i) as f64 * 0.5, -0.25 * i as f64]))
        .collect();
    let fan = [[0, 3, 6], [0, 6, 9], [0, 9, 12], [0, 12, 3]];
    let det = DetectedTile {
        owned: 5,
        cands: fan
            .iter()
            .map(|&tri| Candidate {
                tri,
                confidence: 0.9,
            })
            .collect(),
        coords: coords.clone(),
    };
    put("state_record", "detected.bin", &det.encode());
    let rec = FinalRecord {
        faces: fan.to_vec(),
        frags: vec![0, 0, 1, 1],
        vertices: coords.clone(),
        ops: vec![FragOp::Add, FragOp::Add, FragOp::Union(0, 1, true), FragOp::Volume(0, 1.5)],
        carried: vec![Carried {
            dest: 2,
            tri: SoupTriangle {
                key: [3, 6, 9],
                votes: 2,
                confidence: 0.7,
            },
            coords: [coords[1].1, coords[2].1, coords[3].1],
        }],
    };
    put("state_record", "final.bin", &rec.encode());
}

fn main() {
    readers();
    model();
    state_records();
}
