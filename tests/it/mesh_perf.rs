//! Timing of the whole assembly on ~1M candidates over 100k points (not a timed assertion).
//! Run: cargo test --release --test it mesh_perf -- --ignored --nocapture

use crate::common::mesh::*;
use circmesh::mesh::{assemble, AssembleOptions};
use rand::seq::SliceRandom;
use rand::Rng;
use std::time::Instant;

fn run(name: &str, vertices: &[[f64; 3]], faces: &[[u32; 3]], target: usize) {
    let mut r = rng(42);
    let mut kept = faces.to_vec();
    kept.shuffle(&mut r);
    kept.truncate(kept.len() * 97 / 100);
    let mut cands = candidates_from_faces(&kept, &mut r, (0.8, 1.0));
    cands.retain(|_| r.random_bool(0.85));
    let n_noise = target.saturating_sub(cands.len());
    cands.extend(noise_candidates(
        vertices.len(),
        faces,
        n_noise,
        &mut r,
        (0.3, 0.95),
    ));
    cands.shuffle(&mut r);
    let t = Instant::now();
    let (mesh, stats) = assemble(vertices, &cands, &AssembleOptions::default());
    let secs = t.elapsed().as_secs_f64();
    let truth = face_set(faces);
    let got = face_set(&mesh.faces);
    let rec = truth.iter().filter(|k| got.contains(*k)).count();
    eprintln!(
        "{name}: {} points, {} candidates, {} soup triangles -> {} faces in {secs:.3} s \
         ({} threads)\n  stages {:?}\n  manifold {:?}\n  holes {:?}\n  report {:?}\n  true faces recovered {:.4}",
        vertices.len(),
        cands.len(),
        stats.soup_triangles,
        mesh.faces.len(),
        rayon::current_num_threads(),
        stats.seconds,
        stats.manifold,
        stats.holes,
        stats.report,
        rec as f64 / truth.len() as f64
    );
    assert!(stats.report.is_manifold());
}

#[test]
#[ignore]
fn perf_torus_100k_points_1m_candidates() {
    let t = torus(400, 250, 1);
    run("torus", &t.vertices, &t.faces, 1_000_000);
}

#[test]
#[ignore]
fn perf_refined_elephant() {
    let Some(m) = load("refined_elephant.off") else {
        return;
    };
    let target = m.vertices.len() * 10;
    run("refined_elephant", &m.vertices, &m.faces, target);
}
