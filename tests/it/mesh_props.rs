//! Randomised property tests: whatever the soup, the assembled mesh is edge- and
//! vertex-manifold, keeps the input vertices, is deterministic and independent of the
//! candidate order.

use crate::common::mesh::*;
use circmesh::mesh::{assemble, check_mesh, AssembleOptions, Candidate, CompleteOptions, Mesh};
use rand::seq::SliceRandom;
use rand::Rng;
use rand_pcg::Pcg64;
use std::collections::HashSet;

fn random_points(r: &mut Pcg64, n: usize, flat: bool) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            let z = if flat { 0.0 } else { r.random_range(0.0..1.0) };
            [r.random_range(0.0..1.0), r.random_range(0.0..1.0), z]
        })
        .collect()
}

fn knn(points: &[[f64; 3]], k: usize) -> Vec<Vec<u32>> {
    points
        .iter()
        .map(|p| {
            let mut d: Vec<(f64, u32)> = points
                .iter()
                .enumerate()
                .map(|(j, q)| {
                    let e = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                    (e[0] * e[0] + e[1] * e[1] + e[2] * e[2], j as u32)
                })
                .collect();
            d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            d.iter().skip(1).take(k).map(|x| x.1).collect()
        })
        .collect()
}

/// Random candidates among k nearest neighbours.
fn knn_soup(r: &mut Pcg64, points: &[[f64; 3]], per_point: usize) -> Vec<Candidate> {
    let nb = knn(points, 8);
    let mut out = Vec::new();
    for (p, ns) in nb.iter().enumerate() {
        for _ in 0..per_point {
            let a = ns[r.random_range(0..ns.len())];
            let b = ns[r.random_range(0..ns.len())];
            out.push(Candidate {
                tri: [p as u32, a, b],
                confidence: r.random_range(0.0..1.0),
            });
        }
        // neighbours often confirm each other's triangles
        if r.random_bool(0.5) && ns.len() >= 2 {
            let (a, b) = (ns[0], ns[1]);
            for t in [[p as u32, a, b], [a, b, p as u32], [b, p as u32, a]] {
                if r.random_bool(0.7) {
                    out.push(Candidate {
                        tri: t,
                        confidence: r.random_range(0.5..1.0),
                    });
                }
            }
        }
    }
    out
}

fn check_result(
    name: &str,
    vertices: &[[f64; 3]],
    cands: &[Candidate],
    opts: &AssembleOptions,
) -> Mesh {
    let (mesh, stats) = assemble(vertices, cands, opts);
    let rep = check_mesh(&mesh);
    assert!(rep.is_manifold(), "{name}: {rep:?}\n{stats:?}");
    assert_eq!(rep.non_manifold_edges, 0, "{name}");
    assert_eq!(rep.non_manifold_vertices, 0, "{name}");
    assert_eq!(rep.degenerate_faces, 0, "{name}");
    assert_eq!(rep.duplicate_faces, 0, "{name}");
    assert_eq!(
        stats.safety_removed, 0,
        "{name}: the safety net had to act: {stats:?}"
    );
    if stats.orient.non_orientable == 0 {
        assert_eq!(rep.inconsistent_edges, 0, "{name}: {stats:?}");
    }
    assert_eq!(mesh.vertices.len(), vertices.len());
    // every face is a candidate, a hole-filling face or a pinch-repair face
    let cand_keys: HashSet<[u32; 3]> = cands.iter().map(|c| key(c.tri)).collect();
    let foreign = mesh
        .faces
        .iter()
        .filter(|t| !cand_keys.contains(&key(**t)))
        .count();
    // (second-chance faces are candidates; geometric proposals are not)
    assert!(
        foreign
            <= stats.holes.faces_added
                + stats.crack_holes.faces_added
                + stats.shadow_holes.faces_added
                + stats.manifold.pinch_faces
                + stats.complete.pinch_faces
                + stats.sources.geometric,
        "{name}: {foreign} faces from nowhere"
    );
    let s = &stats.sources;
    assert_eq!(
        s.confident + s.second_chance + s.geometric + s.hole_filling,
        mesh.faces.len(),
        "{name}: faces by source {s:?}"
    );
    if opts.confident_threshold.is_none() {
        assert_eq!(s.second_chance, 0, "{name}");
    }
    if !opts.complete.proposals && !opts.complete.close_cracks {
        assert_eq!(s.geometric, 0, "{name}");
    }
    mesh
}

/// Completion stages on, off, or with wide proposals (cracks up to 8 spacings).
fn completion(seed: u64) -> CompleteOptions {
    let mut c = CompleteOptions::default();
    match seed % 4 {
        0 => {}
        1 => {
            c.proposals = false;
            c.close_cracks = false;
            c.close_shadows = false;
        }
        2 => {
            c.proposal.max_radius = 4.0;
            c.proposal.min_quality = 0.05;
            c.crack.max_width = 8.0;
        }
        _ => c.close_cracks = false,
    }
    c
}

#[test]
fn random_knn_soups() {
    for seed in 0..200u64 {
        let mut r = rng(seed);
        let n = r.random_range(20..200);
        let flat = seed % 5 == 0;
        let pts = random_points(&mut r, n, flat);
        let per = r.random_range(2..10);
        let cands = knn_soup(&mut r, &pts, per);
        let opts = AssembleOptions {
            max_hole: [0, 3, 8, 20, 60][seed as usize % 5],
            min_dihedral_deg: [20.0, 0.0, 10.0][seed as usize % 3],
            repair_pinches: seed % 7 != 0,
            confident_threshold: [None, Some(0.5), Some(0.8)][seed as usize % 3],
            complete: completion(seed),
            ..Default::default()
        };
        let name = format!("knn seed {seed}");
        let m1 = check_result(&name, &pts, &cands, &opts);
        // deterministic and independent of the candidate order
        let mut shuffled = cands.clone();
        shuffled.shuffle(&mut r);
        let (m2, _) = assemble(&pts, &shuffled, &opts);
        assert_eq!(m1.faces, m2.faces, "{name}: order dependence");
    }
}

#[test]
fn dense_random_triples() {
    // few vertices, many conflicting triangles
    for seed in 0..200u64 {
        let mut r = rng(1000 + seed);
        let n = r.random_range(4..25);
        let pts = random_points(&mut r, n, false);
        let m = r.random_range(1..200);
        let cands: Vec<Candidate> = (0..m)
            .map(|_| Candidate {
                tri: [
                    r.random_range(0..n as u32),
                    r.random_range(0..n as u32),
                    r.random_range(0..n as u32),
                ],
                confidence: r.random_range(0.0..1.0),
            })
            .collect();
        let opts = AssembleOptions {
            max_hole: [0, 5, 30][seed as usize % 3],
            min_dihedral_deg: [20.0, 0.0][seed as usize % 2],
            confident_threshold: [None, Some(0.3), Some(0.7)][seed as usize % 3],
            complete: completion(seed / 3),
            ..Default::default()
        };
        check_result(&format!("dense seed {seed}"), &pts, &cands, &opts);
    }
}

#[test]
fn corrupted_tori() {
    for seed in 0..60u64 {
        let mut r = rng(2000 + seed);
        let nu = r.random_range(6..30);
        let nv = r.random_range(5..20);
        let t = torus(nu, nv, seed);
        let mut faces = t.faces.clone();
        faces.shuffle(&mut r);
        let drop = r.random_range(0..faces.len() / 3);
        faces.drain(..drop);
        let mut cands = candidates_from_faces(&faces, &mut r, (0.3, 1.0));
        cands.retain(|_| r.random_bool(0.7));
        let n_noise = r.random_range(0..2 * t.faces.len());
        cands.extend(noise_candidates(
            t.vertices.len(),
            &t.faces,
            n_noise,
            &mut r,
            (0.0, 1.0),
        ));
        let opts = AssembleOptions {
            max_hole: [0, 4, 12, 40][seed as usize % 4],
            confident_threshold: [None, Some(0.6)][seed as usize % 2],
            complete: completion(seed / 2),
            ..Default::default()
        };
        check_result(&format!("torus seed {seed}"), &t.vertices, &cands, &opts);
    }
}

#[test]
fn hostile_inputs_do_not_panic() {
    let mut r = rng(77);
    let mut pts = random_points(&mut r, 50, false);
    pts[3] = [f64::NAN, 0.0, 0.0];
    pts[4] = [f64::INFINITY, 1.0, 0.0];
    pts[5] = pts[6]; // coincident points
    let mut cands = knn_soup(&mut r, &pts, 6);
    cands.push(Candidate {
        tri: [0, 1, 1000],
        confidence: 0.9,
    });
    cands.push(Candidate {
        tri: [u32::MAX, 1, 2],
        confidence: f32::NAN,
    });
    cands.push(Candidate {
        tri: [5, 6, 7],
        confidence: f32::INFINITY,
    });
    let m = check_result("hostile", &pts, &cands, &AssembleOptions::default());
    for t in &m.faces {
        assert!(!t.contains(&3) && !t.contains(&4) && !t.contains(&1000));
    }
    // empty inputs
    let (m, s) = assemble(&[], &[], &AssembleOptions::default());
    assert!(m.faces.is_empty() && s.report.is_manifold());
    // no candidates: no face from the detector; proposals alone still give a manifold mesh
    let off = AssembleOptions {
        complete: CompleteOptions {
            proposals: false,
            close_cracks: false,
            close_shadows: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let (m, s) = assemble(&pts, &[], &off);
    assert!(m.faces.is_empty());
    assert_eq!(s.sources, Default::default());
    let m = check_result("no candidates", &pts, &[], &AssembleOptions::default());
    for t in &m.faces {
        assert!(!t.contains(&3) && !t.contains(&4) && !t.contains(&6));
    }
}

#[test]
fn enforce_manifold_on_raw_face_sets() {
    for seed in 0..300u64 {
        let mut r = rng(5000 + seed);
        let n = r.random_range(3..40u32);
        let m = r.random_range(0..150);
        let faces: Vec<[u32; 3]> = (0..m)
            .map(|_| {
                [
                    r.random_range(0..n + 2), // a few out-of-range indices
                    r.random_range(0..n),
                    r.random_range(0..n),
                ]
            })
            .collect();
        let rank: Vec<u32> = (0..faces.len() as u32)
            .map(|_| r.random_range(0..1000))
            .collect();
        let mut alive = vec![true; faces.len()];
        let removed = circmesh::mesh::enforce_manifold(n as usize, &faces, &rank, &mut alive);
        let kept: Vec<[u32; 3]> = faces
            .iter()
            .zip(&alive)
            .filter(|x| *x.1)
            .map(|x| *x.0)
            .collect();
        assert_eq!(kept.len() + removed, faces.len());
        let rep = circmesh::mesh::check_faces(n as usize, &kept);
        assert!(rep.is_manifold(), "seed {seed}: {rep:?}");
        assert_eq!(rep.degenerate_faces, 0);
    }
}
