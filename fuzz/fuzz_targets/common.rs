//! Shared oracle for the reader targets: no panic, no absurd allocation or hang (libFuzzer's
//! -rss_limit_mb / -timeout), one-line errors, face indices in range, and the streaming reader
//! agreeing exactly with the whole-file reader.

use circmesh::io::{read_input_from_bytes, stream_points_from_bytes};
use std::path::Path;

fn one_line(e: &impl std::fmt::Display) {
    let s = e.to_string();
    assert!(
        !s.contains('\n') && !s.contains('\r'),
        "multi-line error: {s:?}"
    );
}

pub fn check_reader(data: &[u8], name: &str) {
    let path = Path::new(name);
    let mut points = None;
    for want_faces in [false, true] {
        match read_input_from_bytes(data, path, want_faces) {
            Ok(d) => {
                assert!(!d.points.is_empty());
                if let Some(faces) = &d.faces {
                    assert!(want_faces);
                    for f in faces {
                        assert!(f.iter().all(|&v| (v as usize) < d.points.len()));
                    }
                }
                if !want_faces {
                    assert!(d.faces.is_none());
                    points = Some(d.points);
                }
            }
            Err(e) => one_line(&e),
        }
    }
    let mut streamed: Vec<[f64; 3]> = Vec::new();
    let r = stream_points_from_bytes(data, path, &mut |c| streamed.extend_from_slice(c));
    match (r, points) {
        (Ok(n), Some(p)) => {
            assert_eq!(n as usize, streamed.len());
            let bits = |v: &[[f64; 3]]| -> Vec<[u64; 3]> {
                v.iter().map(|q| q.map(f64::to_bits)).collect()
            };
            assert!(bits(&streamed) == bits(&p), "streamed points differ");
        }
        (Err(e), None) => one_line(&e),
        (Ok(_), None) => panic!("stream_points accepted what read_input refused"),
        (Err(e), Some(_)) => panic!("stream_points refused what read_input accepted: {e}"),
    }
}
