//! Hostile inputs for the readers and the model importer (docs/fuzzing.md): inputs found by
//! `cargo fuzz` and the hostile-header cases checked by hand. Each must be refused (or read)
//! cleanly: no panic, within a few seconds, and without any single allocation above
//! `MAX_ALLOC`, however large the counts the file claims.

use circmesh::io::{read_input_from_bytes, stream_points_from_bytes, FormatError, InputError};
use circmesh::model::onnx::ModelProto;
use circmesh::model::Model;
use prost::Message;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Records the largest single allocation request, so a test fails when a reader sizes a buffer
/// from an untrusted count (even where the OS would lazily map it).
struct Tracking;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        System.alloc_zeroed(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LARGEST.fetch_max(new, Ordering::Relaxed);
        System.realloc(p, l, new)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

/// Largest single allocation allowed while reading one hostile input. The readers cap
/// count-based reservations at 2^20 records (24 MiB of points).
const MAX_ALLOC: usize = 64 << 20;
/// A guard that works answers in milliseconds; this only catches hangs.
const DEADLINE: Duration = Duration::from_secs(10);

/// Serialises the tests: the allocation high-water mark is process-wide.
static SERIAL: Mutex<()> = Mutex::new(());

/// Runs `f` on a worker thread; fails if it panics, takes longer than `DEADLINE` or makes an
/// allocation above `MAX_ALLOC`.
fn bounded<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    LARGEST.store(0, Ordering::Relaxed);
    let (tx, rx) = std::sync::mpsc::channel();
    let start = Instant::now();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    let out = match rx.recv_timeout(DEADLINE) {
        Ok(v) => v,
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            panic!("{what}: no answer after {DEADLINE:?} (hang)")
        }
        Err(_) => panic!("{what}: panicked"),
    };
    let largest = LARGEST.load(Ordering::Relaxed);
    assert!(
        largest <= MAX_ALLOC,
        "{what}: allocated {largest} bytes at once in {:?}",
        start.elapsed()
    );
    out
}

/// Reads `bytes` as `name` (with and without faces, and streamed) under [`bounded`]; returns
/// the with-faces result. Errors must be one line.
fn read(name: &'static str, bytes: Vec<u8>) -> Result<circmesh::io::InputData, FormatError> {
    bounded(name, move || {
        let path = Path::new(name);
        let mut streamed = 0usize;
        let s = stream_points_from_bytes(&bytes, path, &mut |c| streamed += c.len());
        let points = read_input_from_bytes(&bytes, path, false);
        assert_eq!(s.is_ok(), points.is_ok(), "stream and whole read disagree");
        let r = read_input_from_bytes(&bytes, path, true);
        for e in [s.err(), points.err(), r.as_ref().err().map(clone_err)]
            .into_iter()
            .flatten()
        {
            assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
        }
        r.map_err(|e| match e {
            InputError::Format { error, .. } => error,
            other => panic!("{name}: expected a format error, got {other}"),
        })
    })
}

fn clone_err(e: &InputError) -> InputError {
    match e {
        InputError::Format { path, error } => InputError::Format {
            path: path.clone(),
            error: error.clone(),
        },
        other => panic!("unexpected error {other}"),
    }
}

fn ply(format: &str, header_body: &str, data: &[u8]) -> Vec<u8> {
    let mut b = format!("ply\nformat {format} 1.0\n{header_body}end_header\n").into_bytes();
    b.extend_from_slice(data);
    b
}

const XYZ_PROPS: &str = "property float x\nproperty float y\nproperty float z\n";

// ---------------------------------------------------------------- PLY

#[test]
fn ply_huge_vertex_count_with_ten_bytes_of_data() {
    for (format, data) in [
        ("binary_little_endian", &[7u8; 10][..]),
        ("binary_big_endian", &[7u8; 10][..]),
        ("ascii", &b"1 2 3\n4 5\n"[..]),
    ] {
        let header = format!("element vertex 4000000000\n{XYZ_PROPS}");
        // refused from the header and the file size, before anything is read or reserved
        let err = read("huge.ply", ply(format, &header, data)).unwrap_err();
        assert!(
            matches!(
                err,
                FormatError::DeclaredTooLarge {
                    count: 4000000000,
                    ..
                }
            ),
            "{format}: {err}"
        );
    }
}

#[test]
fn ply_huge_face_count() {
    let header = format!(
        "element vertex 3\n{XYZ_PROPS}element face 4000000000\n\
         property list uchar int vertex_indices\n"
    );
    let mut data = vec![0u8; 36];
    data.extend([3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
    let err = read("faces.ply", ply("binary_little_endian", &header, &data)).unwrap_err();
    assert!(
        matches!(
            &err,
            FormatError::DeclaredTooLarge {
                element,
                count: 4000000000,
                ..
            } if element == "face"
        ),
        "{err}"
    );
}

#[test]
fn ply_huge_list_lengths() {
    // A skipped list (extra vertex property) and the face list itself claim 2^32-1 items.
    let header = format!("element vertex 1\n{XYZ_PROPS}property list uint uchar junk\n");
    let mut data = vec![0u8; 12];
    data.extend([0xff; 4]);
    data.extend([1, 2, 3]);
    let err = read("list.ply", ply("binary_little_endian", &header, &data)).unwrap_err();
    assert!(
        matches!(err, FormatError::Truncated { got: 0, .. }),
        "{err}"
    );

    let header = format!(
        "element vertex 3\n{XYZ_PROPS}element face 1\nproperty list uint int vertex_indices\n"
    );
    let mut data = vec![0u8; 36];
    data.extend([0xff; 4]);
    data.extend([0; 12]);
    let err = read("flist.ply", ply("binary_little_endian", &header, &data)).unwrap_err();
    assert!(
        matches!(err, FormatError::Truncated { got: 0, .. }),
        "{err}"
    );

    // ASCII list lengths that are not small non-negative integers are refused by value.
    for len in ["-1", "2.5", "1e30", "nan", "4294967296"] {
        // A float count type, so every value reaches the length check.
        let header = format!(
            "element vertex 1\n{XYZ_PROPS}element face 1\nproperty list float int vertex_indices\n"
        );
        let body = format!("0 0 0\n{len} 0 0 0\n");
        let err = read("alist.ply", ply("ascii", &header, body.as_bytes())).unwrap_err();
        assert!(
            err.to_string().contains("bad list length"),
            "length {len}: {err}"
        );
    }
}

#[test]
fn ply_truncated_lists() {
    let header = format!(
        "element vertex 3\n{XYZ_PROPS}element face 2\nproperty list uchar int vertex_indices\n"
    );
    let mut data = vec![0u8; 36];
    data.extend([3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
    data.extend([4, 0, 0, 0, 0, 1, 0]);
    let err = read("tl.ply", ply("binary_big_endian", &header, &data)).unwrap_err();
    assert!(
        matches!(err, FormatError::Truncated { got: 1, .. }),
        "{err}"
    );
    // ASCII: one record per line, so the short list is reported on its own line
    let body = b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n5 0 1\n";
    let err = read("tla.ply", ply("ascii", &header, body)).unwrap_err();
    assert!(
        matches!(&err, FormatError::BadValue { location, msg }
            if location == "body line 5" && msg.contains("fewer values")),
        "{err}"
    );
}

#[test]
fn ply_huge_count_of_empty_records_is_skipped_at_once() {
    // An element without properties has empty records: any count is read instantly (the
    // ASCII reader used to loop `count` times, i.e. forever for 2^64-1).
    for format in ["ascii", "binary_little_endian"] {
        let header = format!("element junk 18446744073709551615\nelement vertex 1\n{XYZ_PROPS}");
        let data: &[u8] = if format == "ascii" {
            b"1 2 3\n"
        } else {
            &[0; 12]
        };
        let d = read("empty.ply", ply(format, &header, data)).unwrap();
        assert_eq!(d.points.len(), 1, "{format}");
    }
}

#[test]
fn ply_wide_binary_records_do_not_size_buffers_by_record_width() {
    // 40,000 double properties (a 320 KB record, header < 1 MiB): the binary fast path used to
    // allocate 8192 records' worth (2.6 GB) for one vertex.
    let mut header = String::from("element vertex 2\n");
    for i in 0..40_000 {
        header += &format!("property double p{i}\n");
    }
    header += XYZ_PROPS;
    let mut data = vec![0u8; 2 * (40_000 * 8 + 12)];
    let at = 40_000 * 8;
    data[at..at + 4].copy_from_slice(&1.5f32.to_le_bytes());
    let d = read("wide.ply", ply("binary_little_endian", &header, &data)).unwrap();
    assert_eq!(d.points, vec![[1.5, 0.0, 0.0], [0.0, 0.0, 0.0]]);
}

#[test]
fn ply_header_over_one_mib_is_refused() {
    let mut header = String::new();
    while header.len() < 1 << 21 {
        header += "comment padding padding padding padding padding padding padding\n";
    }
    header += &format!("element vertex 1\n{XYZ_PROPS}");
    let err = read("big.ply", ply("ascii", &header, b"1 2 3\n")).unwrap_err();
    assert_eq!(err, FormatError::UnterminatedHeader);
}

#[test]
fn ply_absurd_counts_and_indices_are_refused() {
    let header = "element vertex 18446744073709551616\n".to_string() + XYZ_PROPS;
    let err = read("c.ply", ply("ascii", &header, b"")).unwrap_err();
    assert!(err.to_string().contains("bad element count"), "{err}");
    let header = format!(
        "element vertex 1\n{XYZ_PROPS}element face 1\nproperty list uchar double vertex_indices\n"
    );
    for idx in ["-1", "4294967296", "nan", "inf", "0.5"] {
        let body = format!("0 0 0\n3 0 0 {idx}\n");
        let err = read("i.ply", ply("ascii", &header, body.as_bytes())).unwrap_err();
        assert!(
            matches!(
                err,
                FormatError::BadValue { .. } | FormatError::BadIndex { .. }
            ),
            "index {idx}: {err}"
        );
    }
}

// ---------------------------------------------------------------- XYZ / OFF / OBJ

#[test]
fn xyz_line_over_one_mib_is_refused() {
    let mut b = b"1 2 3\n".to_vec();
    b.extend(std::iter::repeat_n(b'7', 3 << 20));
    assert_eq!(read("long.xyz", b).unwrap_err(), FormatError::LineTooLong);
}

#[test]
fn off_huge_counts() {
    let err = read(
        "huge.off",
        b"OFF\n4000000000 4000000000 0\n0 0 0\n1 1 1\n".to_vec(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            FormatError::Truncated {
                got: 2,
                expected: 4000000000,
                ..
            }
        ),
        "{err}"
    );
    let err = read("huge-kw.off", b"OFF 18446744073709551615 1 0\n".to_vec()).unwrap_err();
    assert!(
        matches!(err, FormatError::Truncated { got: 0, .. }),
        "{err}"
    );
}

#[test]
fn off_huge_face_sizes_and_indices() {
    let head = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n";
    for face in [
        "4000000000 0 1 2",
        "18446744073709551615 0 1 2",
        "18446744073709551616 0 1 2",
        "-3 0 1 2",
        "3 0 1",
    ] {
        let err = read("f.off", format!("{head}{face}\n").into_bytes()).unwrap_err();
        assert!(matches!(err, FormatError::BadValue { .. }), "{face}: {err}");
    }
    for face in ["3 0 1 3", "3 0 1 4294967296", "3 0 1 18446744073709551615"] {
        let err = read("i.off", format!("{head}{face}\n").into_bytes()).unwrap_err();
        assert!(matches!(err, FormatError::BadIndex { .. }), "{face}: {err}");
    }
}

#[test]
fn obj_extreme_face_indices() {
    let head = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    for face in [
        "f 1 2 0",
        "f 1 2 4",
        "f 1 2 -4",
        "f 1 2 -9223372036854775808",
        "f 1 2 9223372036854775807",
    ] {
        let err = read("i.obj", format!("{head}{face}\n").into_bytes()).unwrap_err();
        assert!(matches!(err, FormatError::BadIndex { .. }), "{face}: {err}");
    }
    for face in ["f 1 2 9223372036854775808", "f 1 2 x", "f 1/2/3 /1 2"] {
        let err = read("v.obj", format!("{head}{face}\n").into_bytes()).unwrap_err();
        assert!(matches!(err, FormatError::BadValue { .. }), "{face}: {err}");
    }
}

// ---------------------------------------------------------------- model importer

fn test_model() -> ModelProto {
    let b =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/random-model.onnx"))
            .unwrap();
    ModelProto::decode(&b[..]).unwrap()
}

fn with_config(f: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let mut p = test_model();
    let meta = p
        .metadata_props
        .iter_mut()
        .find(|e| e.key == "circmesh.config")
        .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&meta.value).unwrap();
    f(&mut v);
    meta.value = v.to_string();
    p.encode_to_vec()
}

/// Imports under [`bounded`]; the error must be one line naming the file.
fn import(what: &'static str, bytes: Vec<u8>) -> Result<Model, String> {
    bounded(what, move || {
        Model::from_bytes(&bytes, "m.onnx").map_err(|e| {
            let s = e.to_string();
            assert!(s.starts_with("model file m.onnx: "), "{s}");
            assert!(!s.contains('\n') && !s.contains('\r'), "multi-line: {s:?}");
            s
        })
    })
}

#[test]
fn model_sizes_that_overflow_are_refused() {
    let big = 1usize << 40;
    type Edit = Box<dyn FnOnce(&mut serde_json::Value) + Send>;
    let cases: [(&str, Edit); 4] = [
        (
            "anchor cells",
            Box::new(move |v| {
                v["anchors"]["n_rho"] = big.into();
                v["anchors"]["n_theta"] = big.into();
            }),
        ),
        (
            "star width",
            Box::new(move |v| {
                v["widths"]["point"] = serde_json::json!([8, 8, big]);
                v["widths"]["star_beta"] = big.into();
            }),
        ),
        (
            "offset width",
            Box::new(move |v| {
                v["anchors"]["n_rho"] = big.into();
                v["s"] = big.into();
            }),
        ),
        ("k", Box::new(|v| v["k"] = usize::MAX.into())),
    ];
    for (what, f) in cases {
        let err = import("overflow", with_config(f)).unwrap_err();
        assert!(err.contains("too large"), "{what}: {err}");
    }
}

#[test]
fn model_names_with_newlines_give_one_line_errors() {
    let mut p = test_model();
    let g = p.graph.as_mut().unwrap();
    g.node[1].input[0] = "evil\nname\r".into();
    let err = import("newline", p.encode_to_vec()).unwrap_err();
    assert!(err.contains("evil\\nname\\r"), "{err}");
    let b = with_config(|v| v["architecture"] = "circnet\nstar".into());
    let err = import("newline-arch", b).unwrap_err();
    assert!(err.contains("circnet\\nstar"), "{err}");
}

/// Found by `cargo fuzz run model_import` before the fix, after 55,000 runs (11 s): the seed
/// model (fuzz/seeds/model_import/tiny-model.onnx) with the first node's second input renamed
/// to "pe\x01\0\0\nq" in place; the refusal quoted the name with its raw newline.
#[test]
fn fuzz_found_model_newline_in_input_name() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz/model-newline-in-input-name.onnx");
    let err = import("fuzz-found", std::fs::read(path).unwrap()).unwrap_err();
    assert!(
        err.contains("node 0: input pe\\u{1}\\u{0}\\u{0}\\nq, expected initializer pe.freq"),
        "{err}"
    );
    // Same run (fork mode, 5 min, 8 crashes of this one kind): the Concat node's output
    // renamed to "pe.o\0\r", quoted as the name the next node should read.
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz/model-newline-in-output-name.onnx");
    let err = import("fuzz-found", std::fs::read(path).unwrap()).unwrap_err();
    assert!(
        err.contains("node 4: input pe.out, expected pe.o\\u{0}\\r"),
        "{err}"
    );
}

#[test]
fn model_odd_varints_and_lengths() {
    let cases: Vec<(&'static str, Vec<u8>)> = vec![
        // ir_version with an 11-byte varint.
        (
            "overlong varint",
            [&[0x08][..], &[0x80; 10], &[0x01]].concat(),
        ),
        // Varint cut off at the end of the file.
        ("cut varint", vec![0x08, 0xff, 0xff]),
        // producer_name claiming 2^63 bytes.
        (
            "huge length",
            [&[0x12][..], &[0xff; 8], &[0x7f], b"abc"].concat(),
        ),
        // graph (tag 7) claiming 2^32-1 bytes.
        (
            "huge submessage",
            vec![0x3a, 0xff, 0xff, 0xff, 0xff, 0x0f, 0],
        ),
        // 100,000 nested unknown groups (tag 15, start group): prost's recursion limit.
        ("deep groups", [0x7bu8].repeat(100_000)),
        // Field number 0 and an end-group tag with no start.
        ("tag zero", vec![0x00, 0x01]),
        ("stray end group", vec![0x7c]),
        // Packed float_data of an initializer claiming more bytes than remain.
        (
            "packed overrun",
            vec![0x3a, 0x06, 0x2a, 0x04, 0x22, 0xff, 0xff, 0x03],
        ),
    ];
    for (what, b) in cases {
        let err = import(what, b).unwrap_err();
        assert!(err.contains("corrupted/truncated ONNX"), "{what}: {err}");
    }
}

#[test]
fn model_tensor_dims_that_overflow_or_lie() {
    for dims in [vec![1i64 << 40, 1 << 40], vec![-1, 8], vec![i64::MAX, 2]] {
        let mut p = test_model();
        let g = p.graph.as_mut().unwrap();
        let t = g
            .initializer
            .iter_mut()
            .find(|t| t.name == "star.b")
            .unwrap();
        t.dims = dims.clone();
        let err = import("dims", p.encode_to_vec()).unwrap_err();
        assert!(err.contains("star.b"), "{dims:?}: {err}");
    }
    // A shape constant whose dims promise 2^40 values but holds 4.
    let mut p = test_model();
    let g = p.graph.as_mut().unwrap();
    let name = g
        .node
        .iter()
        .find(|n| n.op_type == "Reshape")
        .unwrap()
        .input[1]
        .clone();
    let t = g.initializer.iter_mut().find(|t| t.name == name).unwrap();
    t.dims = vec![1 << 40];
    let err = import("const dims", p.encode_to_vec()).unwrap_err();
    assert!(err.contains(&name), "{err}");
    // And one whose element count overflows usize.
    let mut p = test_model();
    let g = p.graph.as_mut().unwrap();
    let t = g.initializer.iter_mut().find(|t| t.name == name).unwrap();
    t.dims = vec![1 << 62, 4];
    let err = import("const numel", p.encode_to_vec()).unwrap_err();
    assert!(err.contains("bad dims"), "{err}");
}

#[test]
fn model_deeply_nested_metadata_json() {
    let mut p = test_model();
    let meta = p
        .metadata_props
        .iter_mut()
        .find(|e| e.key == "circmesh.config")
        .unwrap();
    meta.value = "[".repeat(200_000);
    let err = import("deep json", p.encode_to_vec()).unwrap_err();
    assert!(err.contains("not valid JSON"), "{err}");
}

#[test]
fn valid_model_imports_within_bounds() {
    // The guards do not refuse a real model (tests/data/random-model.onnx).
    assert!(import("valid", test_model().encode_to_vec()).is_ok());
}
