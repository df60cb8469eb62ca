//! Reading speed of circmesh's readers: `cargo run --release --example read_speed -- FILE...`.
//!
//! For each file: the best of three whole reads (`io::read_points`, the in-memory path) and of
//! three streamed reads (`io::stream_points`, the out-of-core path), as one JSON object per
//! line: points, seconds, points per second, and a checksum of the coordinates so a reader
//! that skipped work would show. `bench/read_speed.py` runs it beside the Python readers.

use std::path::Path;
use std::time::Instant;

fn best_of_three(mut f: impl FnMut() -> (u64, f64)) -> (u64, f64, f64) {
    let mut best = f64::INFINITY;
    let mut out = (0, 0.0);
    for _ in 0..3 {
        let t = Instant::now();
        out = f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (out.0, out.1, best)
}

fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        eprintln!("usage: read_speed FILE...");
        std::process::exit(2);
    }
    for file in files {
        let path = Path::new(&file);
        let whole = best_of_three(|| match circmesh::io::read_points(path) {
            Ok(c) => (c.points.len() as u64, c.points.iter().flatten().sum()),
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        });
        let streamed = best_of_three(|| {
            let mut sum = 0.0;
            let n = circmesh::io::stream_points(path, &mut |chunk| {
                sum += chunk.iter().flatten().sum::<f64>();
            })
            .unwrap_or_else(|e| {
                eprintln!("{e}");
                std::process::exit(1);
            });
            (n, sum)
        });
        println!(
            "{}",
            serde_json::json!({
                "file": file,
                "points": whole.0,
                "checksum": whole.1,
                "whole_s": whole.2,
                "streamed_points": streamed.0,
                "streamed_checksum": streamed.1,
                "streamed_s": streamed.2,
            })
        );
    }
}
