//! Orientation: randomly flipped faces come out consistently oriented (and outward).

use crate::common::mesh::*;
use circmesh::mesh::{assemble, check_faces, orient_faces, AssembleOptions, Candidate};
use rand::Rng;
use std::collections::HashMap;

/// Number of directed edges used more than once: 0 means every interior edge is traversed once
/// in each direction (on an edge-manifold mesh).
fn direction_violations(faces: &[[u32; 3]]) -> usize {
    let mut d: HashMap<(u32, u32), usize> = HashMap::new();
    for t in faces {
        for i in 0..3 {
            *d.entry((t[i], t[(i + 1) % 3])).or_default() += 1;
        }
    }
    d.values().filter(|&&n| n > 1).count()
}

fn signed_volume(v: &[[f64; 3]], faces: &[[u32; 3]]) -> f64 {
    faces
        .iter()
        .map(|t| {
            let (a, b, c) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
            a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0])
        })
        .sum()
}

#[test]
fn flipped_torus_is_reoriented() {
    for seed in 0..20 {
        let t = torus(20 + seed, 12, seed as u64);
        let mut r = rng(seed as u64);
        let mut faces = t.faces.clone();
        let mut n_flipped = 0;
        for f in &mut faces {
            if r.random_bool(0.5) {
                f.swap(0, 1);
                n_flipped += 1;
            }
        }
        assert!(direction_violations(&faces) > 0);
        let st = orient_faces(&t.vertices, &mut faces, true);
        assert_eq!(st.components, 1);
        assert_eq!(st.non_orientable, 0);
        assert!(st.flipped_faces > 0 && n_flipped > 0);
        assert_eq!(direction_violations(&faces), 0);
        assert!(check_faces(t.vertices.len(), &faces).is_consistently_oriented());
        assert!(signed_volume(&t.vertices, &faces) > 0.0);
    }
}

#[test]
fn flipped_real_mesh_through_assemble() {
    let Some(m) = load("fandisk.off") else { return };
    let mut r = rng(9);
    // candidates with random windings (tri[0] stays the predicting vertex)
    let mut cands: Vec<Candidate> = candidates_from_faces(&m.faces, &mut r, (0.8, 1.0));
    for c in &mut cands {
        if r.random_bool(0.5) {
            c.tri.swap(1, 2);
        }
    }
    let (mesh, stats) = assemble(&m.vertices, &cands, &AssembleOptions::default());
    assert_eq!(stats.orient.non_orientable, 0);
    assert_eq!(direction_violations(&mesh.faces), 0);
    assert!(signed_volume(&mesh.vertices, &mesh.faces) > 0.0);
    let rep = check_faces(mesh.vertices.len(), &mesh.faces);
    assert!(rep.is_closed() && rep.is_consistently_oriented());
}

#[test]
fn two_components_and_open_patch() {
    // a tetrahedron (closed, inward) and a separate open square
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [3.0, 0.0, 0.0],
        [4.0, 0.0, 0.0],
        [4.0, 1.0, 0.0],
        [3.0, 1.0, 0.0],
    ];
    let mut faces = vec![
        [0, 1, 2],
        [0, 3, 1],
        [1, 3, 2],
        [0, 2, 3],
        [4, 5, 6],
        [4, 7, 6],
    ];
    let st = orient_faces(&v, &mut faces, true);
    assert_eq!(st.components, 2);
    assert_eq!(direction_violations(&faces), 0);
    assert!(signed_volume(&v, &faces[..4]) > 0.0);
}

#[test]
fn moebius_strip_is_reported() {
    // a Möbius strip: a ring of quads whose last one is glued with a half twist
    let n = 12;
    let mut v = Vec::new();
    for i in 0..n {
        let a = i as f64 / n as f64 * std::f64::consts::TAU;
        let w = a / 2.0;
        for s in [-0.3f64, 0.3] {
            let rr = 1.0 + s * w.cos();
            v.push([rr * a.cos(), rr * a.sin(), s * w.sin()]);
        }
    }
    let id = |i: usize, s: usize| (2 * (i % n) + s) as u32;
    let mut faces = Vec::new();
    for i in 0..n {
        let (a0, a1) = (id(i, 0), id(i, 1));
        let (b0, b1) = if i + 1 < n {
            (id(i + 1, 0), id(i + 1, 1))
        } else {
            (id(0, 1), id(0, 0))
        };
        faces.push([a0, b0, b1]);
        faces.push([a0, b1, a1]);
    }
    let rep = check_faces(v.len(), &faces);
    assert!(rep.is_manifold());
    let st = orient_faces(&v, &mut faces, true);
    assert_eq!(st.non_orientable, 1);
    assert_eq!(st.components, 1);
    // it is still manifold, and the seam is the only inconsistency
    let rep = check_faces(v.len(), &faces);
    assert!(rep.is_manifold());
    assert!(rep.inconsistent_edges >= 1 && rep.inconsistent_edges <= 2);
}
