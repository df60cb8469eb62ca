//! Assembly on real meshes (CGAL sample data): exact recovery and recovery under noise.

use crate::common::mesh::*;
use circmesh::mesh::{assemble, check_mesh, AssembleOptions, Candidate};
use rand::seq::SliceRandom;
use rand::Rng;
use std::collections::HashSet;

/// Every edge used by two faces is traversed once in each direction.
fn consistently_oriented(faces: &[[u32; 3]]) -> bool {
    let mut dir = HashSet::new();
    for t in faces {
        for i in 0..3 {
            if !dir.insert((t[i], t[(i + 1) % 3])) {
                return false;
            }
        }
    }
    true
}

fn exact_recovery(name: &str) {
    let Some(m) = load(name) else { return };
    let mut r = rng(7);
    let cands = candidates_from_faces(&m.faces, &mut r, (0.9, 0.9));
    let opts = AssembleOptions::default();
    let (mesh, stats) = assemble(&m.vertices, &cands, &opts);
    let rep = check_mesh(&mesh);
    eprintln!("{name}: {stats:?}");
    assert_eq!(mesh.vertices, m.vertices);
    assert!(rep.is_manifold(), "{name}: {rep:?}");
    assert_eq!(rep.non_manifold_edges, 0);
    assert_eq!(rep.non_manifold_vertices, 0);
    assert_eq!(
        face_set(&mesh.faces),
        face_set(&m.faces),
        "{name}: face sets differ"
    );
    assert_eq!(mesh.faces.len(), m.faces.len());
    assert_eq!(rep.inconsistent_edges, 0);
    assert!(consistently_oriented(&mesh.faces));
}

#[test]
fn exact_recovery_fandisk() {
    exact_recovery("fandisk.off");
}

#[test]
fn exact_recovery_sphere966() {
    exact_recovery("sphere966.off");
}

#[test]
fn exact_recovery_elephant() {
    exact_recovery("elephant.off");
}

#[test]
fn exact_recovery_closed_mesh_is_outward() {
    let Some(m) = load("sphere966.off") else {
        return;
    };
    let mut r = rng(3);
    let mut cands = candidates_from_faces(&m.faces, &mut r, (0.5, 1.0));
    cands.shuffle(&mut r);
    let (mesh, _) = assemble(&m.vertices, &cands, &AssembleOptions::default());
    // signed volume > 0
    let c: [f64; 3] = [0.0; 3];
    let mut vol = 0.0;
    for t in &mesh.faces {
        let p = |i: usize| {
            let v = mesh.vertices[t[i] as usize];
            [v[0] - c[0], v[1] - c[1], v[2] - c[2]]
        };
        let (a, b, d) = (p(0), p(1), p(2));
        vol += a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0])
            + a[2] * (b[0] * d[1] - b[1] * d[0]);
    }
    assert!(vol > 0.0, "volume {vol}");
}

struct NoisyResult {
    kept_recovered: f64,
    total_recovered: f64,
    boundary_with_holes: usize,
    boundary_without: usize,
    false_faces: usize,
    faces: usize,
}

fn noisy(
    name: &str,
    seed: u64,
    drop_frac: f64,
    noise_per_face: f64,
    retain: f64,
) -> Option<NoisyResult> {
    let m = load(name)?;
    let mut r = rng(seed);
    let truth = face_set(&m.faces);
    let mut kept: Vec<[u32; 3]> = m.faces.clone();
    kept.shuffle(&mut r);
    let n_drop = (drop_frac * kept.len() as f64).round() as usize;
    kept.drain(..n_drop);
    let kept_set = face_set(&kept);
    let mut cands = candidates_from_faces(&kept, &mut r, (0.8, 1.0));
    // each vertex sees its true face with probability `retain` (fewer votes)
    cands.retain(|_| r.random_bool(retain));
    let n_noise = (noise_per_face * m.faces.len() as f64) as usize;
    let noise = noise_candidates(m.vertices.len(), &m.faces, n_noise, &mut r, (0.3, 0.95));
    cands.extend(noise);
    cands.shuffle(&mut r);
    let opts = AssembleOptions::default();
    let (mesh, stats) = assemble(&m.vertices, &cands, &opts);
    let rep = check_mesh(&mesh);
    eprintln!("{name} seed {seed}: {stats:?}");
    assert!(rep.is_manifold(), "{name}: {rep:?}");
    assert_eq!(rep.non_manifold_edges, 0);
    assert_eq!(rep.non_manifold_vertices, 0);
    assert_eq!(rep.duplicate_faces, 0);
    assert_eq!(rep.degenerate_faces, 0);
    let got = face_set(&mesh.faces);
    let kept_rec = kept_set.iter().filter(|k| got.contains(*k)).count();
    let total_rec = truth.iter().filter(|k| got.contains(*k)).count();
    // neither hole filling nor the geometric completion (which closes these small holes too)
    let no_holes = AssembleOptions {
        max_hole: 0,
        complete: circmesh::mesh::CompleteOptions {
            proposals: false,
            close_cracks: false,
            close_shadows: false,
            ..Default::default()
        },
        ..opts
    };
    let (mesh0, _) = assemble(&m.vertices, &cands, &no_holes);
    let rep0 = check_mesh(&mesh0);
    assert!(rep0.is_manifold(), "{name} without holes: {rep0:?}");
    let res = NoisyResult {
        kept_recovered: kept_rec as f64 / kept_set.len() as f64,
        total_recovered: total_rec as f64 / truth.len() as f64,
        boundary_with_holes: rep.boundary_edges,
        boundary_without: rep0.boundary_edges,
        false_faces: got.len() - total_rec,
        faces: got.len(),
    };
    eprintln!(
        "{name}: kept recovered {:.4}, all true faces {:.4}, boundary edges {} -> {} after hole filling, false faces {}",
        res.kept_recovered,
        res.total_recovered,
        res.boundary_without,
        res.boundary_with_holes,
        got.len() - total_rec
    );
    Some(res)
}

fn noisy_check(name: &str, seed: u64) {
    let Some(r) = noisy(name, seed, 0.05, 0.5, 0.85) else {
        return;
    };
    assert!(
        r.kept_recovered >= 0.99,
        "kept recovered {}",
        r.kept_recovered
    );
    assert!(
        r.total_recovered >= 0.97,
        "total recovered {}",
        r.total_recovered
    );
    assert!(
        r.false_faces * 100 < r.faces,
        "false faces {} of {}",
        r.false_faces,
        r.faces
    );
    assert!(r.boundary_without > 0);
    assert!(
        r.boundary_with_holes * 10 <= r.boundary_without,
        "hole filling: {} -> {}",
        r.boundary_without,
        r.boundary_with_holes
    );
}

/// Harder: 40% of the per-vertex predictions missing (many single-vote true faces), as much
/// noise as true faces.
fn noisy_hard_check(name: &str, seed: u64) {
    let Some(r) = noisy(name, seed, 0.05, 1.0, 0.6) else {
        return;
    };
    assert!(
        r.kept_recovered >= 0.97,
        "kept recovered {}",
        r.kept_recovered
    );
    assert!(
        r.false_faces * 20 < r.faces,
        "false faces {} of {}",
        r.false_faces,
        r.faces
    );
    assert!(r.boundary_with_holes * 4 <= r.boundary_without);
}

#[test]
fn noisy_hard_fandisk() {
    noisy_hard_check("fandisk.off", 31);
}

#[test]
fn noisy_hard_elephant() {
    noisy_hard_check("elephant.off", 32);
}

#[test]
fn noisy_fandisk() {
    noisy_check("fandisk.off", 11);
}

#[test]
fn noisy_sphere966() {
    noisy_check("sphere966.off", 12);
}

#[test]
fn noisy_elephant() {
    noisy_check("elephant.off", 13);
}

#[test]
fn open_mesh_keeps_its_border() {
    // mech-holes-shark has large boundary loops (> max_hole) that must stay open
    let Some(m) = load("mech-holes-shark.off") else {
        return;
    };
    let orig = circmesh::mesh::check_faces(m.vertices.len(), &m.faces);
    let mut r = rng(5);
    let cands: Vec<Candidate> = candidates_from_faces(&m.faces, &mut r, (0.9, 1.0));
    let truth = face_set(&m.faces);
    // without the fold test and the geometric completion: exactly the input faces
    let plain = circmesh::mesh::CompleteOptions {
        proposals: false,
        close_cracks: false,
        close_shadows: false,
        ..Default::default()
    };
    let no_fold = AssembleOptions {
        min_dihedral_deg: 0.0,
        complete: plain.clone(),
        ..Default::default()
    };
    let (mesh, stats) = assemble(&m.vertices, &cands, &no_fold);
    let rep = check_mesh(&mesh);
    assert!(rep.is_manifold());
    assert_eq!(face_set(&mesh.faces), truth);
    assert_eq!(rep.boundary_edges, orig.boundary_edges);
    assert_eq!(stats.holes.too_large, 4);
    assert_eq!(rep.inconsistent_edges, 0);
    // with it: two sliver flaps on the border fold back by < 20 degrees and are refused
    let folds = AssembleOptions {
        complete: plain,
        ..Default::default()
    };
    let (mesh, stats) = assemble(&m.vertices, &cands, &folds);
    let rep = check_mesh(&mesh);
    assert!(rep.is_manifold());
    let got = face_set(&mesh.faces);
    let missing = truth.iter().filter(|k| !got.contains(*k)).count();
    assert_eq!(missing, stats.manifold.refused_fold);
    assert!(missing <= 2, "missing {missing}");
    assert!(got.is_subset(&truth));
    // with the completion: the four openings are measured as openings and stay open loops;
    // proposals may only fill dents of their rims (an angle of at most 100 degrees: here the
    // corners of the CAD holes, one triangle each, 10% of the border edges)
    let (mesh, stats) = assemble(&m.vertices, &cands, &AssembleOptions::default());
    let rep = check_mesh(&mesh);
    assert!(rep.is_manifold());
    assert_eq!(rep.non_manifold_vertices, 0);
    assert_eq!(stats.complete.long_loops, 4);
    assert_eq!(stats.complete.crack_loops, 0);
    let long = circmesh::mesh::boundary_loops(mesh.vertices.len(), &mesh.faces)
        .iter()
        .filter(|l| l.len() > 20)
        .count();
    assert_eq!(long, 4);
    assert!(
        rep.boundary_edges * 100 >= orig.boundary_edges * 85,
        "{} of {}",
        rep.boundary_edges,
        orig.boundary_edges
    );
    let got = face_set(&mesh.faces);
    assert!(truth.iter().filter(|k| !got.contains(*k)).count() <= 2);
}

/// Survey over every CGAL sample mesh that is manifold: how many faces exact recovery loses.
#[test]
#[ignore]
fn survey_exact_recovery() {
    let Some(dir) = cgal_dir() else { return };
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "off"))
        .collect();
    names.sort();
    for p in names {
        let Some(m) = read_off(&p) else { continue };
        let orig = circmesh::mesh::check_faces(m.vertices.len(), &m.faces);
        if !orig.is_manifold()
            || orig.duplicate_faces > 0
            || orig.degenerate_faces > 0
            || m.faces.is_empty()
        {
            continue;
        }
        let mut r = rng(1);
        let cands = candidates_from_faces(&m.faces, &mut r, (0.9, 0.9));
        let t = std::time::Instant::now();
        let (mesh, stats) = assemble(&m.vertices, &cands, &AssembleOptions::default());
        let rep = check_mesh(&mesh);
        assert!(rep.is_manifold());
        let truth = face_set(&m.faces);
        let got = face_set(&mesh.faces);
        let missing = truth.iter().filter(|k| !got.contains(*k)).count();
        eprintln!(
            "{:<32} faces {:>7} missing {:>4} (fold {:>3}, invalid {:>3}) added {:>4} inconsistent {} {:.3}s",
            p.file_name().and_then(|n| n.to_str()).unwrap_or("?"),
            m.faces.len(),
            missing,
            stats.manifold.refused_fold,
            stats.manifold.invalid,
            got.len() + missing - truth.len(),
            rep.inconsistent_edges,
            t.elapsed().as_secs_f64()
        );
    }
}

#[test]
fn exact_recovery_with_single_votes() {
    // every face predicted by one of its vertices only, random confidences
    let Some(m) = load("fandisk.off") else { return };
    let mut r = rng(21);
    let cands: Vec<Candidate> = m
        .faces
        .iter()
        .map(|t| {
            let k = r.random_range(0..3);
            Candidate {
                tri: [t[k], t[(k + 1) % 3], t[(k + 2) % 3]],
                confidence: r.random_range(0.5..1.0),
            }
        })
        .collect();
    let (mesh, stats) = assemble(&m.vertices, &cands, &AssembleOptions::default());
    assert_eq!(face_set(&mesh.faces), face_set(&m.faces), "{stats:?}");
    assert!(check_mesh(&mesh).is_closed());
    assert!(consistently_oriented(&mesh.faces));
}
