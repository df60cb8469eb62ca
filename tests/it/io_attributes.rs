//! Per-point attributes from files written by independent tools (laspy + lazrs for LAS 1.2
//! format 3, LAS 1.4 format 6 and LAZ 1.4 format 8, and extra bytes of every kind in LAS 1.4
//! format 7 and LAZ 1.2 format 1: uint8, int16, float64, a scaled int32, a scaled int16
//! array; pye57 for a two-scan E57 with colours and intensity, and through pye57's
//! libE57Format bindings one with every per-point field the `e57` crate reads, invalid
//! flags, invalid records and a scaled-integer time stamp; Open3D for PLY, an OBJ with
//! vertex colours, PCD in its three encodings and PTS; NumPy for a CloudCompare CSV;
//! tests/python/attribute_fixtures.py): circmesh reads each attribute under the writing
//! tool's name, in its type, with the values that tool reads back, and the output PLY's
//! vertices carry them, read back per vertex, in memory, out of core (spilled) and streamed.
//! `--attributes` picks and orders them, refuses unknown names before any work (exit 2), and
//! OBJ keeps the colours. Without the venv's python the tests are skipped (as io_scanners).

use crate::common::cli::{mesh_cpu, run as circmesh};
use crate::common::python::run_script;
use circmesh::io::{
    attribute_fields, read_mesh, read_points_with_attributes, stream_points_with_attributes,
    AttributeField,
};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn fixtures() -> Option<&'static Path> {
    static DIR: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        run_script("attribute_fixtures.py", &[dir.path()]).then_some(dir)
    })
    .as_ref()
    .map(|d| d.path())
}

const ALL: [&str; 14] = [
    "attrs_v2_f3.las",
    "attrs_v4_f6.las",
    "attrs_v4_f8.laz",
    "extra_v4_f7.las",
    "extra_v2_f1.laz",
    "attrs.e57",
    "fields.e57",
    "o3d.ply",
    "o3d.obj",
    "o3d_ascii.pcd",
    "o3d_binary.pcd",
    "o3d_compressed.pcd",
    "o3d.pts",
    "cc_attrs.csv",
];

/// What the writing tool reads back: positions, `(name, PLY type)` and row-major values.
struct Truth {
    xyz: Vec<[f64; 3]>,
    names: Vec<(String, String)>,
    values: Vec<f64>,
}

fn side(file: &Path, ext: &str) -> PathBuf {
    let mut name = file.as_os_str().to_owned();
    name.push(ext);
    PathBuf::from(name)
}

fn f64s(path: &Path) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap();
    bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

fn truth(file: &Path) -> Truth {
    let xyz = f64s(&side(file, ".f64"))
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let names = std::fs::read_to_string(side(file, ".names"))
        .unwrap()
        .lines()
        .map(|l| {
            let (n, t) = l.split_once(' ').unwrap();
            (n.to_string(), t.to_string())
        })
        .collect();
    Truth {
        xyz,
        names,
        values: f64s(&side(file, ".values")),
    }
}

fn named(fields: &[AttributeField]) -> Vec<(String, String)> {
    fields
        .iter()
        .map(|f| (f.name.clone(), f.ty.ply_name().to_string()))
        .collect()
}

/// `values` (rows of `fields`) hold exactly the truth's columns `want` (all when `None`).
fn assert_values(what: &str, fields: &[AttributeField], values: &[f64], t: &Truth, want: &[usize]) {
    let width = t.names.len();
    let expected: Vec<(String, String)> = want.iter().map(|&k| t.names[k].clone()).collect();
    assert_eq!(named(fields), expected, "{what}: attribute names and types");
    assert_eq!(
        values.len(),
        t.xyz.len() * want.len(),
        "{what}: value count"
    );
    for (i, row) in values.chunks_exact(want.len().max(1)).enumerate() {
        for (&k, &v) in want.iter().zip(row) {
            let w = t.values[i * width + k];
            assert!(
                v.to_bits() == w.to_bits(),
                "{what}: point {i} {} is {v}, the writer read back {w}",
                t.names[k].0
            );
        }
    }
}

fn every(t: &Truth) -> Vec<usize> {
    (0..t.names.len()).collect()
}

fn assert_positions(what: &str, got: &[[f64; 3]], t: &Truth) {
    assert_eq!(got.len(), t.xyz.len(), "{what}: point count");
    let moved = got
        .iter()
        .zip(&t.xyz)
        .filter(|(a, b)| a.map(f64::to_bits) != b.map(f64::to_bits))
        .count();
    assert_eq!(moved, 0, "{what}: {moved} points differ from the writer's");
}

#[test]
fn io_attributes_are_read_as_the_writing_tool_reads_them() {
    let Some(dir) = fixtures() else { return };
    for name in ALL {
        let path = dir.join(name);
        let t = truth(&path);
        let fields = attribute_fields(&path).unwrap();
        assert_eq!(named(&fields), t.names, "{name}: header fields");
        let (cloud, attrs) = read_points_with_attributes(&path).unwrap();
        assert_positions(name, &cloud.points, &t);
        assert_values(name, &attrs.fields, &attrs.values, &t, &every(&t));
        let (mut values, mut n) = (Vec::new(), 0);
        stream_points_with_attributes(&path, &mut |c, v| {
            n += c.len();
            values.extend_from_slice(v);
        })
        .unwrap();
        assert_eq!(n, t.xyz.len());
        assert_values(
            &format!("{name} streamed"),
            &fields,
            &values,
            &t,
            &every(&t),
        );
    }
}

/// Meshes `input` into `output` with `extra` flags and checks that the output's vertices are
/// the writer's points carrying the truth's columns `want`, and that it has faces.
fn mesh_and_check(input: &Path, output: &Path, extra: &[&str], want: &[usize]) {
    let what = format!("{} {extra:?}", input.display());
    let run = mesh_cpu(input, output, extra);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{what}: {err}");
    let t = truth(input);
    let (cloud, attrs) = read_points_with_attributes(output).unwrap();
    assert_positions(&what, &cloud.points, &t);
    assert_values(&what, &attrs.fields, &attrs.values, &t, want);
    let faces = read_mesh(output).unwrap().faces.len();
    assert!(faces > t.xyz.len(), "{what}: only {faces} faces");
}

#[test]
fn io_attributes_reach_the_output_vertices_in_memory() {
    let Some(dir) = fixtures() else { return };
    let out = tempfile::tempdir().unwrap();
    for name in ALL {
        let input = dir.join(name);
        let t = truth(&input);
        mesh_and_check(
            &input,
            &out.path().join(format!("{name}.ply")),
            &[],
            &every(&t),
        );
    }
    open3d_reads_back(&dir.join("o3d.ply"), &out.path().join("o3d.ply.ply"));
    // ASCII PLY prints each value so that it reads back the same
    let input = dir.join("attrs_v2_f3.las");
    let t = truth(&input);
    mesh_and_check(&input, &out.path().join("a.ply"), &["--ascii"], &every(&t));
}

/// Open3D reads `output` (meshed from the Open3D PLY fixture `input`) with the fixture's
/// positions, normals and colours.
fn open3d_reads_back(input: &Path, output: &Path) {
    if !run_script("open3d_read_back.py", &[output]) {
        return;
    }
    let t = truth(input);
    let rows = f64s(&side(output, ".o3d"));
    assert_eq!(rows.len(), t.xyz.len() * 9);
    for (i, row) in rows.chunks_exact(9).enumerate() {
        assert_eq!(&row[..3], &t.xyz[i][..], "vertex {i}");
        assert_eq!(&row[3..6], &t.values[i * 6..i * 6 + 3], "vertex {i} normal");
        let rgb = row[6..].iter().map(|c| c.round()).collect::<Vec<_>>();
        assert_eq!(rgb, &t.values[i * 6 + 3..i * 6 + 6], "vertex {i} colour");
    }
}

#[test]
fn io_attributes_reach_the_output_vertices_out_of_core() {
    let Some(dir) = fixtures() else { return };
    let out = tempfile::tempdir().unwrap();
    let spilled = ["--tile-points", "150", "--spill-above", "0"];
    for name in [
        "attrs_v4_f8.laz",
        "extra_v2_f1.laz",
        "attrs.e57",
        "fields.e57",
        "o3d_binary.pcd",
        "o3d.ply",
        "o3d.obj",
        "cc_attrs.csv",
    ] {
        let input = dir.join(name);
        let t = truth(&input);
        mesh_and_check(
            &input,
            &out.path().join(format!("{name}.ply")),
            &spilled,
            &every(&t),
        );
    }
    open3d_reads_back(&dir.join("o3d.ply"), &out.path().join("o3d.ply.ply"));
    // in-memory tiles of a file meshed with --tile-points (not spilled)
    let input = dir.join("o3d.pts");
    let t = truth(&input);
    mesh_and_check(
        &input,
        &out.path().join("t.ply"),
        &["--tile-points", "150"],
        &every(&t),
    );
    // streamed tiles: positions only, the final output carries the attributes
    for name in ["attrs_v2_f3.las", "extra_v4_f7.las"] {
        let input = dir.join(name);
        let t = truth(&input);
        let stream = out.path().join(format!("tiles-{name}"));
        let s = stream.to_str().unwrap();
        let flags = ["--tile-points", "150", "--spill-above", "0", "--stream", s];
        mesh_and_check(&input, &out.path().join("s.ply"), &flags, &every(&t));
    }
    let stream = out.path().join("tiles-attrs_v2_f3.las");
    let tile = std::fs::read_dir(&stream)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "ply"))
        .expect("a tile file");
    let tile_fields = attribute_fields(&tile).unwrap();
    assert_eq!(
        named(&tile_fields),
        [("gid".to_string(), "uint".to_string())]
    );
}

#[test]
fn io_attributes_flag_picks_orders_and_refuses_unknown_names_first() {
    let Some(dir) = fixtures() else { return };
    let out = tempfile::tempdir().unwrap();
    let input = dir.join("attrs_v4_f6.las");
    let t = truth(&input);
    let at = |n: &str| t.names.iter().position(|(m, _)| m == n).unwrap();
    let list = ["gps_time", "classification", "intensity"];
    let want: Vec<usize> = list.iter().map(|n| at(n)).collect();
    let joined = list.join(",");
    for extra in [vec![], vec!["--tile-points", "150", "--spill-above", "0"]] {
        let mut flags = vec!["--attributes", joined.as_str()];
        flags.extend(extra);
        mesh_and_check(&input, &out.path().join("l.ply"), &flags, &want);
        flags[1] = "none";
        mesh_and_check(&input, &out.path().join("n.ply"), &flags, &[]);
    }
    // `info` lists what the flag chooses from
    let info = circmesh(&["info", input.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("attributes:  intensity (ushort), return_number (uchar)")
            && text.contains("gps_time (double)"),
        "{text}"
    );
    // unknown names: exit 2 before any work, naming them and what the input has
    let target = out.path().join("never.ply");
    let run = mesh_cpu(&input, &target, &["--attributes", "intensity,colour,rgb"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("--attributes")
            && err.contains("'colour', 'rgb'")
            && err.contains("'gps_time'"),
        "{err}"
    );
    assert!(!target.exists());
    for bad in ["red,,blue", "red,red", ""] {
        let run = mesh_cpu(&input, &target, &["--attributes", bad]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{bad:?}: {err}");
        assert!(err.contains("--attributes"), "{bad:?}: {err}");
    }
}

/// The `v` lines of an OBJ file, as numbers.
/// `circmesh mesh INPUT -o OUTPUT --backend cpu` without `-q`, so warnings are printed.
fn mesh_loud(input: &Path, output: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "mesh",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--backend",
        "cpu",
    ];
    args.extend(extra);
    circmesh(&args)
}

fn obj_vertices(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn io_attributes_obj_keeps_colours_and_off_says_what_it_drops() {
    let Some(dir) = fixtures() else { return };
    let out = tempfile::tempdir().unwrap();
    // uchar colours (Open3D's PLY) over 255, ushort ones (LAS) over 65535, an OBJ's as read
    for (name, full) in [
        ("o3d.ply", 255.0),
        ("attrs_v2_f3.las", 65535.0),
        ("o3d.obj", 1.0),
    ] {
        let input = dir.join(name);
        let t = truth(&input);
        let obj = out.path().join("m.obj");
        let run = mesh_loud(&input, &obj, &[]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{name}: {err}");
        let rgb =
            ["red", "green", "blue"].map(|c| t.names.iter().position(|(n, _)| n == c).unwrap());
        let dropped = t.names.len() - 3;
        assert_eq!(
            err.contains("OBJ stores only vertex colours"),
            dropped > 0,
            "{name}: {err}"
        );
        let v = obj_vertices(&obj);
        assert_eq!(v.len(), t.xyz.len());
        for (i, row) in v.iter().enumerate() {
            assert_eq!(row.len(), 6, "{name}: vertex {i}");
            assert_eq!(&row[..3], &t.xyz[i][..], "{name}: vertex {i}");
            for (k, &c) in rgb.iter().enumerate() {
                let want = t.values[i * t.names.len() + c] / full;
                assert_eq!(row[3 + k], want, "{name}: vertex {i} colour {k}");
            }
        }
    }
    // OFF and STL store no attributes: one warning line, the mesh written all the same
    let input = dir.join("o3d.ply");
    for ext in ["off", "stl"] {
        let path = out.path().join(format!("m.{ext}"));
        let run = mesh_loud(&input, &path, &[]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{ext}: {err}");
        let warned = err.lines().filter(|l| l.contains("not written")).count();
        assert_eq!(warned, 1, "{ext}: {err}");
        assert!(err.contains("nx, ny, nz, red, green, blue"), "{ext}: {err}");
        let quiet = mesh_loud(&input, &path, &["--attributes", "none"]);
        assert!(!String::from_utf8_lossy(&quiet.stderr).contains("not written"));
    }
    // a list naming attributes is checked even when the format drops them
    let run = circmesh(&[
        "mesh",
        input.to_str().unwrap(),
        "-o",
        out.path().join("x.off").to_str().unwrap(),
        "--attributes",
        "alpha",
    ]);
    assert_eq!(run.status.code(), Some(2));
}

#[test]
fn io_attributes_broken_extra_bytes_descriptor_is_one_line_and_none_still_meshes() {
    let Some(dir) = fixtures() else { return };
    let out = tempfile::tempdir().unwrap();
    // laspy's file with the data type of its first descriptor ("quality", two bytes before
    // the name) set to 99, which no LAS version defines
    let mut bytes = std::fs::read(dir.join("extra_v4_f7.las")).unwrap();
    let name = bytes
        .windows(8)
        .position(|w| w == b"quality\0")
        .expect("the descriptor's name");
    bytes[name - 2] = 99;
    let input = out.path().join("broken.las");
    std::fs::write(&input, &bytes).unwrap();
    let target = out.path().join("never.ply");
    let run = mesh_cpu(&input, &target, &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("broken.las")
            && err.contains("Extra Bytes VLR: 'quality' has unknown data type 99"),
        "{err}"
    );
    assert!(!target.exists());
    // the positions need no descriptor
    let t = truth(&dir.join("extra_v4_f7.las"));
    let ply = out.path().join("none.ply");
    let run = mesh_cpu(&input, &ply, &["--attributes", "none"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_positions(
        "--attributes none",
        &read_points_with_attributes(&ply).unwrap().0.points,
        &t,
    );
}
