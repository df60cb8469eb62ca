//! Hole filling on hand-built and real meshes.

use crate::common::mesh::*;
use circmesh::mesh::{boundary_loops, check_faces, fill_holes, HoleOptions};
use rand::seq::SliceRandom;
use std::collections::HashSet;

/// A flat (gently curved) grid of (n+1)^2 vertices.
fn grid(n: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let (x, y) = (i as f64, j as f64);
            v.push([x, y, 0.01 * (x * x + y * y)]);
        }
    }
    let id = |i: usize, j: usize| (i * (n + 1) + j) as u32;
    let mut f = Vec::new();
    for i in 0..n {
        for j in 0..n {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (v, f)
}

#[test]
fn single_missing_face_is_restored() {
    let (v, f) = grid(6);
    let mut faces = f.clone();
    let removed = faces.remove(30);
    let loops = boundary_loops(v.len(), &faces);
    assert_eq!(loops.len(), 2); // outer border and the hole
    let st = fill_holes(&v, &mut faces, &HoleOptions::default());
    assert_eq!(st.filled, 1);
    assert_eq!(st.too_large, 1); // the outer border (24 edges) stays open
    assert_eq!(st.faces_added, 1);
    assert_eq!(face_set(&faces), face_set(&f));
    assert!(face_set(&faces).contains(&key(removed)));
}

#[test]
fn hexagon_hole_gets_four_triangles() {
    let (v, f) = grid(6);
    let centre = (3 * 7 + 3) as u32;
    let faces0: Vec<[u32; 3]> = f.iter().copied().filter(|t| !t.contains(&centre)).collect();
    assert_eq!(faces0.len(), f.len() - 6);
    let mut faces = faces0.clone();
    let st = fill_holes(&v, &mut faces, &HoleOptions::default());
    assert_eq!(st.filled, 1);
    assert_eq!(st.faces_added, 4);
    let rep = check_faces(v.len(), &faces);
    assert!(rep.is_manifold());
    assert_eq!(rep.boundary_edges, 24);
    assert_eq!(rep.unused_vertices, 1); // the removed centre
}

#[test]
fn respects_max_hole() {
    let (v, f) = grid(6);
    let centre = (3 * 7 + 3) as u32;
    let mut faces: Vec<[u32; 3]> = f.iter().copied().filter(|t| !t.contains(&centre)).collect();
    let opts = HoleOptions {
        max_hole: 5,
        ..Default::default()
    };
    let st = fill_holes(&v, &mut faces, &opts);
    assert_eq!(st.filled, 0);
    assert_eq!(st.too_large, 2);
    let opts = HoleOptions {
        max_hole: 0,
        ..Default::default()
    };
    let st = fill_holes(&v, &mut faces, &opts);
    assert_eq!(st, Default::default());
}

#[test]
fn existing_diagonal_is_not_reused() {
    // tetrahedron minus two faces: loop a-b-c-d whose diagonal a-c is already an edge
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 0.9, 0.0],
        [0.5, 0.3, 0.8],
    ];
    // faces abc, acd remain (a=0, b=1, c=2, d=3)
    let mut faces = vec![[0, 1, 2], [0, 2, 3]];
    let st = fill_holes(&v, &mut faces, &HoleOptions::default());
    assert_eq!(st.filled, 1);
    let rep = check_faces(v.len(), &faces);
    assert!(rep.is_closed(), "{rep:?}");
    assert_eq!(
        face_set(&faces),
        face_set(&[[0, 1, 2], [0, 2, 3], [0, 1, 3], [1, 2, 3]])
    );
}

#[test]
fn isolated_triangle_is_not_doubled() {
    let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let mut faces = vec![[0, 1, 2]];
    let st = fill_holes(&v, &mut faces, &HoleOptions::default());
    assert_eq!(faces.len(), 1);
    assert_eq!(st.unfillable, 1);
    // a flat quad made of two triangles: filling would fold onto the quad itself
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let mut faces = vec![[0, 1, 2], [0, 2, 3]];
    fill_holes(&v, &mut faces, &HoleOptions::default());
    assert_eq!(faces.len(), 2);
}

#[test]
fn large_holes_with_ear_clipping() {
    let (v, f) = grid(16);
    // remove a 4x4 block of quads in the middle: a 16-edge loop
    let inside = |t: &[u32; 3]| {
        t.iter().all(|&x| {
            let (i, j) = (x as usize / 17, x as usize % 17);
            (6..=10).contains(&i) && (6..=10).contains(&j)
        })
    };
    let faces0: Vec<[u32; 3]> = f.iter().copied().filter(|t| !inside(t)).collect();
    for dp_max in [3, 40] {
        let mut faces = faces0.clone();
        let opts = HoleOptions {
            max_hole: 30,
            dp_max,
            ..Default::default()
        };
        let st = fill_holes(&v, &mut faces, &opts);
        assert_eq!(st.filled, 1, "dp_max {dp_max}: {st:?}");
        assert_eq!(st.faces_added, 14);
        let rep = check_faces(v.len(), &faces);
        assert!(rep.is_manifold());
        assert_eq!(rep.boundary_edges, 64);
    }
}

#[test]
fn random_holes_in_a_real_mesh() {
    let Some(m) = load("elephant.off") else {
        return;
    };
    let mut r = rng(4);
    for _ in 0..5 {
        let mut faces = m.faces.clone();
        faces.shuffle(&mut r);
        faces.truncate(faces.len() * 95 / 100);
        // drop vertex non-manifoldness created by the random removal
        let mut alive = vec![true; faces.len()];
        let rank: Vec<u32> = (0..faces.len() as u32).collect();
        circmesh::mesh::enforce_manifold(m.vertices.len(), &faces, &rank, &mut alive);
        let mut faces: Vec<[u32; 3]> = faces
            .iter()
            .zip(&alive)
            .filter(|x| *x.1)
            .map(|x| *x.0)
            .collect();
        let before = check_faces(m.vertices.len(), &faces);
        assert!(before.is_manifold());
        let n0 = faces.len();
        let st = fill_holes(&m.vertices, &mut faces, &HoleOptions::default());
        let after = check_faces(m.vertices.len(), &faces);
        assert!(after.is_manifold(), "{after:?}");
        assert_eq!(after.duplicate_faces, 0);
        assert!(
            after.boundary_edges * 10 < before.boundary_edges,
            "{before:?} {after:?} {st:?}"
        );
        assert_eq!(faces.len() - n0, st.faces_added);
        let truth: HashSet<[u32; 3]> = face_set(&m.faces);
        let added_true = faces[n0..]
            .iter()
            .filter(|t| truth.contains(&key(**t)))
            .count();
        assert!(
            added_true * 2 > st.faces_added,
            "{added_true} of {}",
            st.faces_added
        );
    }
}
