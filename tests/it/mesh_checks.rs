//! MeshReport counts on hand-built cases, soup merging, and manifold selection basics.

use circmesh::mesh::{
    check_faces, check_faces_streamed, select_manifold, Candidate, ManifoldOptions, TriangleSoup,
};

#[test]
fn bowtie_vertex() {
    let r = check_faces(5, &[[0, 1, 2], [0, 3, 4]]);
    assert_eq!(r.non_manifold_vertices, 1);
    assert_eq!(r.non_manifold_edges, 0);
    assert_eq!(r.edges, 6);
    assert_eq!(r.boundary_edges, 6);
    assert_eq!(r.components, 1);
    assert!(!r.is_manifold());
}

#[test]
fn three_faces_on_an_edge() {
    let r = check_faces(5, &[[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
    assert_eq!(r.non_manifold_edges, 1);
    assert_eq!(r.edges, 7);
    assert_eq!(r.boundary_edges, 6);
    // both endpoints of the edge; vertices 2, 3, 4 are fine
    assert_eq!(r.non_manifold_vertices, 2);
    assert!(!r.is_manifold());
}

#[test]
fn open_square() {
    let r = check_faces(4, &[[0, 1, 2], [0, 2, 3]]);
    assert_eq!(r.edges, 5);
    assert_eq!(r.boundary_edges, 4);
    assert_eq!(r.non_manifold_edges, 0);
    assert_eq!(r.non_manifold_vertices, 0);
    assert_eq!(r.inconsistent_edges, 0);
    assert_eq!(r.components, 1);
    assert!(r.is_manifold() && !r.is_closed());
    // one face flipped: the diagonal is traversed twice in the same direction
    let r = check_faces(4, &[[0, 1, 2], [0, 3, 2]]);
    assert_eq!(r.inconsistent_edges, 1);
}

const TET: [[u32; 3]; 4] = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];

#[test]
fn closed_tetrahedron() {
    let r = check_faces(4, &TET);
    assert_eq!(r.faces, 4);
    assert_eq!(r.edges, 6);
    assert_eq!(r.boundary_edges, 0);
    assert_eq!(r.non_manifold_edges, 0);
    assert_eq!(r.non_manifold_vertices, 0);
    assert_eq!(r.inconsistent_edges, 0);
    assert_eq!(r.unused_vertices, 0);
    assert_eq!(r.components, 1);
    assert!(r.is_closed() && r.is_consistently_oriented());
    let mut flipped = TET;
    flipped[1].swap(1, 2);
    let r = check_faces(4, &flipped);
    assert_eq!(r.inconsistent_edges, 3);
    assert!(r.is_closed());
}

#[test]
fn unused_degenerate_duplicate_components() {
    let faces = [
        [0, 2, 1],
        [0, 1, 3],
        [1, 2, 3],
        [0, 3, 2],
        [5, 6, 7],
        [7, 6, 5],  // duplicate of the previous (other winding)
        [0, 0, 1],  // repeated vertex
        [0, 1, 99], // out of range
    ];
    let r = check_faces(9, &faces);
    assert_eq!(r.degenerate_faces, 2);
    assert_eq!(r.duplicate_faces, 1);
    assert_eq!(r.unused_vertices, 2); // 4 and 8
    assert_eq!(r.components, 2);
    assert_eq!(r.vertices, 9);
    assert_eq!(r.faces, 8);
}

#[test]
fn double_cone_apex_is_non_manifold() {
    // two closed fans around vertex 0 (two tetrahedra sharing a vertex)
    let mut faces: Vec<[u32; 3]> = TET.to_vec();
    for t in TET {
        faces.push(t.map(|v| if v == 0 { 0 } else { v + 3 }));
    }
    let r = check_faces(7, &faces);
    assert_eq!(r.non_manifold_vertices, 1);
    assert_eq!(r.non_manifold_edges, 0);
    assert_eq!(r.boundary_edges, 0);
}

#[test]
fn closed_and_open_fans_are_manifold() {
    // a hexagon fan around 0 (closed) and its outer ring (open fans)
    let faces: Vec<[u32; 3]> = (0..6).map(|i| [0, 1 + i, 1 + (i + 1) % 6]).collect();
    let r = check_faces(7, &faces);
    assert!(r.is_manifold());
    assert_eq!(r.boundary_edges, 6);
    // remove two non-adjacent faces: vertex 0 now has two fans
    let r = check_faces(7, &[faces[0], faces[1], faces[3], faces[4]]);
    assert_eq!(r.non_manifold_vertices, 1);
}

fn cand(tri: [u32; 3], c: f32) -> Candidate {
    Candidate { tri, confidence: c }
}

#[test]
fn soup_votes_and_confidence() {
    let s = TriangleSoup::from_candidates(&[
        cand([2, 0, 1], 0.5),
        cand([0, 1, 2], 0.7),
        cand([0, 2, 1], 0.9), // same predictor (0) again: no extra vote
        cand([1, 2, 0], 0.6),
        cand([3, 4, 5], 0.2),
        cand([3, 3, 5], 0.9), // repeated vertex: dropped
        cand([6, 7, 8], f32::NAN),
    ]);
    assert_eq!(s.dropped, 1);
    assert_eq!(s.len(), 3);
    let t = s.triangles[0];
    assert_eq!(t.key, [0, 1, 2]);
    assert_eq!(t.votes, 3);
    assert_eq!(t.confidence, 0.9);
    assert_eq!(s.triangles[1].key, [3, 4, 5]);
    assert_eq!(s.triangles[1].votes, 1);
    assert_eq!(s.triangles[2].confidence, 0.0);
}

#[test]
fn soup_two_votes() {
    let s = TriangleSoup::from_candidates(&[
        cand([5, 1, 9], 0.5),
        cand([9, 5, 1], 0.4),
        cand([5, 9, 1], 0.3),
    ]);
    assert_eq!(s.len(), 1);
    assert_eq!(s.triangles[0].key, [1, 5, 9]);
    assert_eq!(s.triangles[0].votes, 2);
    assert_eq!(s.triangles[0].confidence, 0.5);
}

fn plane_hexagon() -> Vec<[f64; 3]> {
    let mut v = vec![[0.0, 0.0, 0.0]];
    for i in 0..6 {
        let a = i as f64 * std::f64::consts::PI / 3.0;
        v.push([a.cos(), a.sin(), 0.0]);
    }
    v
}

#[test]
fn select_refuses_third_face_on_edge_and_prefers_votes() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 0.8, 0.0],
        [0.5, -0.8, 0.0],
        [0.5, 0.3, 0.9],
    ];
    // three triangles on edge 0-1: the two with more votes win
    let cands = [
        cand([0, 1, 2], 0.9),
        cand([1, 2, 0], 0.9),
        cand([0, 1, 3], 0.5),
        cand([3, 0, 1], 0.5),
        cand([4, 0, 1], 0.99),
    ];
    let soup = TriangleSoup::from_candidates(&cands);
    let (faces, st) = select_manifold(&v, &soup, &ManifoldOptions::default());
    let mut keys: Vec<[u32; 3]> = faces
        .iter()
        .map(|t| {
            let mut k = *t;
            k.sort_unstable();
            k
        })
        .collect();
    keys.sort_unstable();
    assert_eq!(keys, vec![[0, 1, 2], [0, 1, 3]]);
    assert_eq!(st.refused_edge, 1);
}

#[test]
fn select_refuses_folds() {
    // triangle 0-1-3 folds back onto 0-1-2 (opening angle ~ 6 degrees)
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 0.8, 0.0],
        [0.5, 0.8, 0.08],
    ];
    let cands = [cand([0, 1, 2], 0.9), cand([0, 1, 3], 0.8)];
    let soup = TriangleSoup::from_candidates(&cands);
    let (faces, st) = select_manifold(&v, &soup, &ManifoldOptions::default());
    assert_eq!(faces.len(), 1);
    assert_eq!(st.refused_fold, 1);
    let no_fold = ManifoldOptions {
        min_dihedral_deg: 0.0,
        ..Default::default()
    };
    let (faces, _) = select_manifold(&v, &soup, &no_fold);
    assert_eq!(faces.len(), 2);
}

#[test]
fn select_never_leaves_a_bowtie() {
    let v = plane_hexagon();
    // two opposite faces of the hexagon fan around vertex 0 only
    let cands = [cand([0, 1, 2], 0.9), cand([0, 4, 5], 0.8)];
    let soup = TriangleSoup::from_candidates(&cands);
    let opts = ManifoldOptions {
        repair_pinches: false,
        ..Default::default()
    };
    let (faces, st) = select_manifold(&v, &soup, &opts);
    assert_eq!(faces.len(), 1);
    assert_eq!(st.removed_nonmanifold, 1);
    assert!(check_faces(v.len(), &faces).is_manifold());
    // with the full fan the growth from separate seeds joins up into one closed fan
    let all: Vec<Candidate> = (0..6)
        .map(|i| {
            cand(
                [0, 1 + i, 1 + (i + 1) % 6],
                0.5 + 0.05 * ((i * 7) % 6) as f32,
            )
        })
        .collect();
    let soup = TriangleSoup::from_candidates(&all);
    let (faces, st) = select_manifold(&v, &soup, &opts);
    assert_eq!(faces.len(), 6, "{st:?}");
    assert_eq!(st.removed_nonmanifold, 0);
}

#[test]
fn pinch_repair_joins_fans() {
    let v = plane_hexagon();
    // the fan around 0 misses faces 2 and 5: vertex 0 has two fans; repair adds them back
    let cands: Vec<Candidate> = [0usize, 1, 3, 4]
        .iter()
        .map(|&i| cand([0, 1 + i as u32, 1 + ((i + 1) % 6) as u32], 0.9))
        .collect();
    let soup = TriangleSoup::from_candidates(&cands);
    let (faces, st) = select_manifold(&v, &soup, &ManifoldOptions::default());
    assert!(check_faces(v.len(), &faces).is_manifold());
    assert!(st.pinch_faces >= 1, "{st:?}");
    assert_eq!(st.removed_nonmanifold, 0, "{st:?}");
    assert!(faces.len() >= 5);
}

#[test]
fn out_of_range_and_degenerate_candidates_are_ignored() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [f64::NAN, 0.0, 0.0],
    ];
    let cands = [
        cand([0, 1, 2], 0.9), // collinear
        cand([0, 1, 7], 0.9), // out of range
        cand([0, 1, 4], 0.9), // NaN vertex
        cand([0, 1, 3], 0.5),
    ];
    let soup = TriangleSoup::from_candidates(&cands);
    let (faces, st) = select_manifold(&v, &soup, &ManifoldOptions::default());
    assert_eq!(st.invalid, 3);
    assert_eq!(faces.len(), 1);
}

/// The streamed check (vertex ranges, one read of the faces into buckets) reports exactly what the
/// in-memory check reports, defects included, whatever the pass size.
#[test]
fn streamed_check_equals_in_memory_check() {
    let n = 9u32;
    let id = |x: u32, y: u32| y * n + x;
    let mut faces = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let (a, b, c, d) = (id(x, y), id(x + 1, y), id(x + 1, y + 1), id(x, y + 1));
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    let nv = (n * n + 5) as usize; // 5 unused vertices
    faces.push(faces[3]); // duplicate
    faces.push([id(0, 0), id(1, 0), n * n]); // third face on a boundary edge: non-manifold
    faces.push([id(4, 4), id(4, 4), id(5, 5)]); // degenerate
    faces.push([0, 1, nv as u32 + 7]); // out of range
    faces.push([id(2, 3), id(3, 2), id(2, 2)]); // inconsistent / crowded edges
    faces.push([n * n + 1, n * n + 2, n * n + 3]); // separate component
    let want = check_faces(nv, &faces);
    assert!(want.non_manifold_edges > 0 && want.duplicate_faces == 1 && want.degenerate_faces == 2);
    let scratch = tempfile::tempdir().unwrap();
    for per_pass in [1, 7, 50, 1000, 1 << 20] {
        let mut reads = 0;
        let got = check_faces_streamed(nv, faces.len(), per_pass, scratch.path(), |sink| {
            reads += 1;
            faces.iter().for_each(|&f| sink(f));
            Ok::<(), std::io::Error>(())
        })
        .unwrap();
        assert_eq!(got, want, "faces per pass {per_pass}");
        // one read of the stream whatever the number of ranges (it was one per range)
        assert_eq!(reads, 1, "faces per pass {per_pass}");
    }
    // the buckets are anonymous files: nothing is left in the scratch directory
    assert_eq!(std::fs::read_dir(scratch.path()).unwrap().count(), 0);
}
