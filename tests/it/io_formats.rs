//! Readers and writers on real files: every PLY encoding, XYZ, OFF, OBJ, and the error cases.

use circmesh::io::{
    info, read_input_from_bytes, read_mesh, read_points, write_mesh, FormatError, InputError,
    InputFormat, OutputError, PlyEncoding,
};
use circmesh::mesh::Mesh;
use std::path::{Path, PathBuf};

const PTS: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.5, 0.0, 0.0],
    [0.0, 2.25, 0.0],
    [0.0, 0.0, -3.125],
];

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[derive(Clone, Copy, PartialEq)]
enum Enc {
    Ascii,
    Le,
    Be,
}

/// One value of a binary PLY record, encoded according to its PLY type name.
fn put(out: &mut Vec<u8>, ty: &str, v: f64, enc: Enc) {
    macro_rules! b {
        ($x:expr) => {
            if enc == Enc::Le {
                out.extend_from_slice(&$x.to_le_bytes())
            } else {
                out.extend_from_slice(&$x.to_be_bytes())
            }
        };
    }
    match ty {
        "float" => b!(v as f32),
        "double" => b!(v),
        "uchar" => b!(v as u8),
        "char" => b!(v as i8),
        "short" => b!(v as i16),
        "ushort" => b!(v as u16),
        "int" => b!(v as i32),
        "uint" => b!(v as u32),
        _ => panic!("type {ty}"),
    }
}

/// A PLY with an extra `camera` element first, vertices with a normal, a colour and a list
/// property, then faces (a triangle and a quad) with an extra scalar.
fn ply_file(enc: Enc, coord: &str) -> Vec<u8> {
    let format = match enc {
        Enc::Ascii => "ascii",
        Enc::Le => "binary_little_endian",
        Enc::Be => "binary_big_endian",
    };
    let mut out = format!(
        "ply\nformat {format} 1.0\ncomment test file\nobj_info made by hand\n\
         element camera 2\nproperty float view_px\nproperty list uchar float params\n\
         element vertex 4\nproperty {coord} nx\nproperty {coord} x\nproperty uchar red\n\
         property {coord} y\nproperty list uchar int tags\nproperty {coord} z\n\
         element face 2\nproperty uchar flags\nproperty list uchar int vertex_indices\n\
         element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n"
    )
    .into_bytes();
    if enc == Enc::Ascii {
        out.extend_from_slice(b"1.5 2 7 8\n-2 1 3\n");
        for (i, p) in PTS.iter().enumerate() {
            let tags = if i % 2 == 0 { "2 5 6" } else { "0" };
            out.extend_from_slice(
                format!("0.5 {} 255 {} {tags} {}\n", p[0], p[1], p[2]).as_bytes(),
            );
        }
        out.extend_from_slice(b"9 3 0 1 2\n1 4 0 1 2 3\n0 1\n");
        return out;
    }
    for cam in [[1.5, 2.0, 7.0, 8.0], [-2.0, 1.0, 3.0, 0.0]] {
        put(&mut out, "float", cam[0], enc);
        let n = cam[1] as usize;
        put(&mut out, "uchar", n as f64, enc);
        for &v in &cam[2..2 + n] {
            put(&mut out, "float", v, enc);
        }
    }
    for (i, p) in PTS.iter().enumerate() {
        put(&mut out, coord, 0.5, enc);
        put(&mut out, coord, p[0], enc);
        put(&mut out, "uchar", 255.0, enc);
        put(&mut out, coord, p[1], enc);
        let tags: &[f64] = if i % 2 == 0 { &[5.0, 6.0] } else { &[] };
        put(&mut out, "uchar", tags.len() as f64, enc);
        for &t in tags {
            put(&mut out, "int", t, enc);
        }
        put(&mut out, coord, p[2], enc);
    }
    for face in [&[0.0, 1.0, 2.0][..], &[0.0, 1.0, 2.0, 3.0]] {
        put(&mut out, "uchar", 9.0, enc);
        put(&mut out, "uchar", face.len() as f64, enc);
        for &v in face {
            put(&mut out, "int", v, enc);
        }
    }
    put(&mut out, "int", 0.0, enc);
    put(&mut out, "int", 1.0, enc);
    out
}

#[test]
fn ply_every_encoding_and_precision() {
    let dir = tempfile::tempdir().unwrap();
    for (enc, encoding) in [
        (Enc::Ascii, PlyEncoding::Ascii),
        (Enc::Le, PlyEncoding::BinaryLittleEndian),
        (Enc::Be, PlyEncoding::BinaryBigEndian),
    ] {
        for coord in ["float", "double"] {
            let path = write(dir.path(), "a.ply", &ply_file(enc, coord));
            let cloud = read_points(&path).unwrap_or_else(|e| panic!("{}: {e}", encoding.name()));
            assert_eq!(cloud.points, PTS, "{} {coord}", encoding.name());
            let mesh = read_mesh(&path).unwrap();
            assert_eq!(mesh.vertices, PTS);
            assert_eq!(
                mesh.faces,
                vec![[0, 1, 2], [0, 1, 2], [0, 2, 3]],
                "quad fan-triangulated"
            );
            let i = info(&path).unwrap();
            assert_eq!(i.format, InputFormat::Ply(encoding));
            assert_eq!((i.points, i.faces), (4, Some(3)));
        }
    }
}

#[test]
fn ply_fast_path_integer_coords_and_vertex_index_name() {
    // All-scalar records take the chunked binary path; integer coordinates are accepted.
    let dir = tempfile::tempdir().unwrap();
    let mut bytes =
        b"ply\r\nformat binary_big_endian 1.0\r\nelement vertex 3\r\nproperty short x\r\n\
property short y\r\nproperty short z\r\nproperty double quality\r\nelement face 1\r\n\
property list uchar uint vertex_index\r\nend_header\r\n"
            .to_vec();
    for p in [[1.0, -2.0, 3.0], [4.0, 5.0, -6.0], [7.0, 8.0, 9.0]] {
        for c in p {
            put(&mut bytes, "short", c, Enc::Be);
        }
        put(&mut bytes, "double", 0.25, Enc::Be);
    }
    put(&mut bytes, "uchar", 3.0, Enc::Be);
    for v in [2.0, 1.0, 0.0] {
        put(&mut bytes, "uint", v, Enc::Be);
    }
    let path = write(dir.path(), "b.ply", &bytes);
    let mesh = read_mesh(&path).unwrap();
    assert_eq!(
        mesh.vertices,
        vec![[1.0, -2.0, 3.0], [4.0, 5.0, -6.0], [7.0, 8.0, 9.0]]
    );
    assert_eq!(mesh.faces, vec![[2, 1, 0]]);
}

#[test]
fn ply_faces_before_vertices() {
    let dir = tempfile::tempdir().unwrap();
    let text = b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n\
element vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n\
3 0 2 1\n0 0 0\n1 0 0\n0 1 0\n";
    let path = write(dir.path(), "fv.ply", text);
    let mesh = read_mesh(&path).unwrap();
    assert_eq!(mesh.faces, vec![[0, 2, 1]]);
    assert_eq!(mesh.vertices.len(), 3);
    assert_eq!(read_points(&path).unwrap().points.len(), 3);
}

#[test]
fn large_binary_ply_reads_fast() {
    let n = 1_000_000;
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\n\
         property float y\nproperty float z\nproperty float nx\nproperty float ny\n\
         property float nz\nend_header\n"
    )
    .into_bytes();
    for i in 0..n {
        for v in [i as f32, 1.0, 2.0, 0.0, 0.0, 1.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "big.ply", &bytes);
    let t = std::time::Instant::now();
    let cloud = read_points(&path).unwrap();
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(cloud.points.len(), n);
    assert_eq!(cloud.points[n - 1], [(n - 1) as f64, 1.0, 2.0]);
    assert!(secs < 1.0, "1M binary points took {secs:.2} s");
}

fn format_error(r: Result<impl std::fmt::Debug, InputError>) -> FormatError {
    match r {
        Err(InputError::Format { error, .. }) => error,
        other => panic!("expected a format error, got {other:?}"),
    }
}

#[test]
fn ply_error_cases() {
    let dir = tempfile::tempdir().unwrap();
    let header = "ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n\
                  property float y\nproperty float z\nend_header\n";
    // Header only: the declared records cannot fit in the file.
    let p = write(dir.path(), "h.ply", header.as_bytes());
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::DeclaredTooLarge {
            element: "vertex".into(),
            count: 100,
            needed: 1200,
            file_bytes: header.len() as u64,
        }
    );
    // Truncated inside the 91st record (header and data together as large as 100 records
    // would need, so the size check alone does not catch it).
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend(std::iter::repeat_n(0u8, 12 * 90 + 5));
    assert!(bytes.len() >= 1200);
    let p = write(dir.path(), "t.ply", &bytes);
    let err = read_points(&p).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: data ends after 90 of 100 vertices (truncated file)",
            p.display()
        )
    );
    // Cut short by more than the header's size: refused from the header and the file size.
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend(std::iter::repeat_n(0u8, 12 * 10 + 5));
    let p = write(dir.path(), "t10.ply", &bytes);
    assert!(matches!(
        format_error(read_points(&p)),
        FormatError::DeclaredTooLarge { count: 100, .. }
    ));
    // Truncated ASCII (a short last line is reported as such, missing lines as truncation),
    // and one with a list property (slow path).
    let p = write(dir.path(), "ta.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5\n");
    assert!(matches!(
        format_error(read_points(&p)),
        FormatError::BadValue { location, .. } if location == "body line 2"
    ));
    let p = write(dir.path(), "tb.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n");
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::Truncated {
            what: "vertices".into(),
            got: 2,
            expected: 3
        }
    );
    let p = write(dir.path(), "tl.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty list uchar int l\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0\x05\0\0\0\0");
    assert!(matches!(
        format_error(read_points(&p)),
        FormatError::Truncated { got: 0, .. }
    ));
    // No end_header, not PLY, empty, garbage in ASCII body, missing z, no vertex element.
    let p = write(
        dir.path(),
        "u.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\n",
    );
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::UnterminatedHeader
    );
    let p = write(dir.path(), "n.ply", b"solid cube\nfacet normal 0 0 1\n");
    assert_eq!(format_error(read_points(&p)), FormatError::NotPly);
    let p = write(dir.path(), "e.ply", b"");
    assert_eq!(format_error(read_points(&p)), FormatError::Empty);
    let p = write(dir.path(), "g.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 zwei 3\n");
    assert!(matches!(
        format_error(read_points(&p)),
        FormatError::BadValue { .. }
    ));
    let p = write(dir.path(), "z.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n");
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::MissingProperty {
            element: "vertex",
            property: "z"
        }
    );
    let p = write(dir.path(), "f.ply", b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n");
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::MissingElement("vertex")
    );
    let p = write(dir.path(), "v0.ply", b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
    assert_eq!(format_error(read_points(&p)), FormatError::NoPoints);
    let p = write(
        dir.path(),
        "bt.ply",
        b"ply\nformat binary_middle_endian 1.0\nend_header\n",
    );
    assert!(matches!(
        format_error(read_points(&p)),
        FormatError::BadHeader { line: 2, .. }
    ));
    // Face index past the vertices.
    let p = write(dir.path(), "fi.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 0 7\n");
    assert!(read_points(&p).is_ok(), "points never read faces");
    assert_eq!(
        format_error(read_mesh(&p)),
        FormatError::BadIndex {
            triangle: 0,
            index: 7,
            vertices: 1
        }
    );
    // A header claiming a huge count must not allocate it up front: refused from the header
    // (beyond u32 indices; below that, against the file size).
    let p = write(dir.path(), "huge.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0");
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::TooManyPoints { count: u64::MAX }
    );
    let p = write(dir.path(), "big.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0");
    assert!(matches!(
        format_error(read_points(&p)),
        FormatError::DeclaredTooLarge {
            count: 4000000000,
            ..
        }
    ));
    // Binary junk after the magic is not read into memory as one giant header line.
    let mut junk = b"ply\n".to_vec();
    junk.extend(std::iter::repeat_n(b'a', 3 << 20));
    let p = write(dir.path(), "junk.ply", &junk);
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::UnterminatedHeader
    );
    // Every error is one line.
    let e = read_points(Path::new("/nonexistent/x.ply")).unwrap_err();
    assert!(matches!(e, InputError::Io { .. }));
    assert!(!e.to_string().contains('\n'));
}

fn fuzz_one(bytes: &[u8], name: &str) {
    for faces in [false, true] {
        if let Err(e) = read_input_from_bytes(bytes, Path::new(name), faces) {
            assert!(!e.to_string().contains('\n'), "{e}");
        }
    }
}

#[test]
fn fuzz_like_inputs_never_panic() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let mut corpus: Vec<(Vec<u8>, &str)> = [Enc::Ascii, Enc::Le, Enc::Be]
        .into_iter()
        .map(|e| (ply_file(e, "double"), "x.ply"))
        .collect();
    corpus.push((OFF.to_vec(), "x.off"));
    corpus.push((OBJ.to_vec(), "x.obj"));
    corpus.push((b"0 0 0 1\n1,2,3\n# c\n4 5 6\n".to_vec(), "x.xyz"));
    for (good, name) in &corpus {
        // Every prefix, every single-byte flip, and random multi-byte damage.
        for cut in 0..good.len() {
            fuzz_one(&good[..cut], name);
        }
        for i in 0..good.len() {
            let mut bad = good.clone();
            bad[i] ^= 0x5a;
            fuzz_one(&bad, name);
        }
        for _ in 0..500 {
            let mut bad = good.clone();
            for _ in 0..rng.random_range(1..8) {
                let i = rng.random_range(0..bad.len());
                bad[i] = *b"0 9-\n.e#/,f3\xff\x00"
                    .get(rng.random_range(0..15))
                    .unwrap_or(&0);
            }
            fuzz_one(&bad, name);
        }
    }
}

const OFF: &[u8] =
    b"OFF\n# comment\n4 2 0\n0 0 0\n1.5 0 0\n0 2.25 0 \n0 0 -3.125\n3 0 1 2 255 0 0\n4 0 1 2 3\n";
const OBJ: &[u8] = b"# obj\nmtllib x.mtl\nv 0 0 0\nv 1.5 0 0 1.0\nvn 0 0 1\nv 0 2.25 0 0.1 0.2 0.3\nv 0 0 -3.125\nf 1/1/1 2//1 3\nf -4 -2 -1\ng x\n";

#[test]
fn xyz_off_obj() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "a.xyz",
        b"# x y z nx ny nz\n0 0 0 0 0 1\n1.5,0,0\n\n0 2.25 0 1 2 3 4   # trailing\n  0 0 -3.125\n",
    );
    let c = read_points(&p).unwrap();
    assert_eq!(c.points, PTS);
    assert!(matches!(
        read_mesh(&p),
        Err(InputError::Format {
            error: FormatError::NoFaceSupport("XYZ"),
            ..
        })
    ));
    let p = write(dir.path(), "b.xyz", b"0 0 0\n1 2\n");
    let e = read_points(&p).unwrap_err().to_string();
    assert!(
        e.contains("line 2") && e.contains("expected 3 coordinates"),
        "{e}"
    );

    let off = OFF;
    let p = write(dir.path(), "a.off", off);
    assert_eq!(read_points(&p).unwrap().points, PTS);
    assert_eq!(
        read_mesh(&p).unwrap().faces,
        vec![[0, 1, 2], [0, 1, 2], [0, 2, 3]]
    );
    // OFF detected by content with an odd extension, counts on the keyword line, colours.
    let p = write(dir.path(), "a.mesh", b"COFF 4 1 0\n0 0 0 1 1 1 1\n1.5 0 0 1 1 1 1\n0 2.25 0 1 1 1 1\n0 0 -3.125 1 1 1 1\n3 3 2 1\n");
    let m = read_mesh(&p).unwrap();
    assert_eq!(
        (m.vertices.as_slice(), m.faces.as_slice()),
        (&PTS[..], &[[3, 2, 1]][..])
    );
    let p = write(dir.path(), "t.off", b"OFF\n4 2 0\n0 0 0\n1 0 0\n");
    assert_eq!(
        format_error(read_points(&p)),
        FormatError::Truncated {
            what: "vertices".into(),
            got: 2,
            expected: 4
        }
    );
    let p = write(dir.path(), "n.off", b"PLY?\n");
    assert_eq!(format_error(read_points(&p)), FormatError::NotOff);

    let obj = OBJ;
    let p = write(dir.path(), "a.obj", obj);
    assert_eq!(read_points(&p).unwrap().points, PTS);
    assert_eq!(read_mesh(&p).unwrap().faces, vec![[0, 1, 2], [0, 2, 3]]);
    let p = write(dir.path(), "b.obj", b"v 0 0 0\nf 1 2 3\n");
    assert!(matches!(
        format_error(read_mesh(&p)),
        FormatError::BadIndex { index: 2, .. }
    ));

    let p = write(dir.path(), "a.stl", b"solid x\n");
    let e = read_points(&p).unwrap_err();
    assert_eq!(
        format_error(Err::<(), _>(e)),
        FormatError::UnknownExtension(".stl".into())
    );
    let p = write(dir.path(), "empty.xyz", b"");
    assert_eq!(format_error(read_points(&p)), FormatError::Empty);
    let p = write(dir.path(), "comments.xyz", b"# nothing\n\n");
    assert_eq!(format_error(read_points(&p)), FormatError::NoPoints);
    let p = write(dir.path(), "long.xyz", &vec![b'1'; 3 << 20]);
    assert_eq!(format_error(read_points(&p)), FormatError::LineTooLong);
    let p = write(dir.path(), "bin.xyz", &[0xff, 0xfe, 0x00, 0x41, 0x0a]);
    assert_eq!(format_error(read_points(&p)), FormatError::NotText);
}

fn sample_mesh() -> Mesh {
    Mesh {
        vertices: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [f64::NAN, 0.0, 0.0],
        ],
        faces: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    }
}

fn same_vertices(a: &[[f64; 3]], b: &[[f64; 3]]) -> bool {
    a.len() == b.len()
        && a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
}

#[test]
fn writer_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sample_mesh();
    for name in ["out.ply", "out.obj", "OUT.OBJ"] {
        let path = dir.path().join(name);
        write_mesh(&path, &mesh).unwrap();
        let back = read_mesh(&path).unwrap();
        assert!(same_vertices(&back.vertices, &mesh.vertices), "{name}");
        assert_eq!(back.faces, mesh.faces, "{name}");
    }
    // Overwriting works and the temporary file is gone.
    write_mesh(&dir.path().join("out.ply"), &mesh).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 3, "{names:?}");
    // Precision: f64 vertices survive OBJ exactly; PLY float rounds to f32; huge values use double.
    let precise = Mesh {
        vertices: vec![[0.1, 1e-30, 1e30], [1e300, 2.0, 3.0], [0.0, 1.0, 2.0]],
        faces: vec![[0, 1, 2]],
    };
    let obj = dir.path().join("p.obj");
    write_mesh(&obj, &precise).unwrap();
    assert_eq!(read_mesh(&obj).unwrap(), precise);
    let ply = dir.path().join("p.ply");
    write_mesh(&ply, &precise).unwrap();
    assert_eq!(
        read_mesh(&ply).unwrap(),
        precise,
        "double chosen when f32 would overflow"
    );
}

#[test]
fn writer_errors_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no/such/dir/out.ply");
    let e = write_mesh(&missing, &sample_mesh()).unwrap_err();
    assert!(matches!(e, OutputError::MissingDir { .. }), "{e}");
    assert!(e.to_string().contains("does not exist"));
    let e = write_mesh(dir.path(), &sample_mesh()).unwrap_err();
    assert!(matches!(e, OutputError::IsDirectory { .. }), "{e}");
    let bad = Mesh {
        vertices: vec![[0.0; 3]; 2],
        faces: vec![[0, 1, 2]],
    };
    let target = dir.path().join("bad.ply");
    assert!(matches!(
        write_mesh(&target, &bad),
        Err(OutputError::BadIndex { index: 2, .. })
    ));
    assert!(!target.exists());
    // A read-only directory (skipped when running as root, which ignores permissions).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        if std::fs::write(ro.join("probe"), b"").is_err() {
            let e = write_mesh(&ro.join("out.ply"), &sample_mesh()).unwrap_err();
            assert!(matches!(e, OutputError::Io { .. }), "{e}");
        }
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "only ro/ remains"
    );
}

#[test]
fn info_summarises_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::from("# a patch with one NaN and one duplicate\n");
    for i in 0..100 {
        text.push_str(&format!("{} {} {}\n", i % 10, i / 10, (i % 3) as f64 * 0.1));
    }
    text.push_str("nan 0 0\n0 0 0\n");
    let p = write(dir.path(), "cloud.xyz", text.as_bytes());
    let i = info(&p).unwrap();
    assert_eq!(
        (i.points, i.non_finite, i.duplicates, i.faces),
        (102, 1, 1, None)
    );
    assert!((i.mean_spacing.unwrap() - 1.0).abs() < 0.05);
    let shown = i.to_string();
    assert!(
        shown.contains("points:      102 (1 NaN/Inf, 1 exact duplicates)"),
        "{shown}"
    );
    assert!(
        shown.contains("meshable:    no: 1 point(s) have NaN"),
        "{shown}"
    );
    assert!(shown.lines().count() <= 8, "{shown}");
}
