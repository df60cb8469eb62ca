//! Whole-mesh repair: removes faces until every edge has at most two faces and every vertex a
//! single fan. The greedy selection uses it after pinch repair, assembly as a safety net.

use crate::mesh::topo::{ekey, fans};
use rayon::prelude::*;

/// Removes faces (marking `alive[f] = false`) until no edge has more than two faces and every
/// vertex's faces form a single edge-connected fan. At an edge with more than two faces the two
/// best-ranked (lowest `rank`) faces stay; at a vertex with several fans the fan with the most
/// faces stays (ties: best rank). Faces with out-of-range or repeated indices are removed.
/// Returns the number of faces removed. O(F log F).
pub fn enforce_manifold(
    n_vertices: usize,
    faces: &[[u32; 3]],
    rank: &[u32],
    alive: &mut [bool],
) -> usize {
    enforce_manifold_keep(n_vertices, faces, rank, alive, &[], Crowding::Possible)
}

/// Whether an edge of the faces may hold more than two of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crowding {
    Possible,
    /// The caller knows none does (its edge index says so; removing faces never makes one):
    /// the edge sort, 24 bytes per face corner and the largest allocation of a seam batch's
    /// re-meshing, is skipped. The same faces are removed.
    Absent,
}

/// [`enforce_manifold`] where the faces with `keep[f]` rank before all others, and at a vertex
/// with several fans the fan holding a kept face stays (kept faces must be manifold together;
/// they are then never removed).
pub fn enforce_manifold_keep(
    n_vertices: usize,
    faces: &[[u32; 3]],
    rank: &[u32],
    alive: &mut [bool],
    keep: &[bool],
    crowding: Crowding,
) -> usize {
    let nf = faces.len().min(alive.len());
    let mut removed = remove_bad_faces(n_vertices, faces, alive, nf);
    if crowding == Crowding::Possible {
        removed += remove_crowded_edges(faces, rank, alive, keep, nf);
    }
    removed + resolve_fans(n_vertices, faces, rank, alive, keep, None)
}

/// [`enforce_manifold_keep`] on the faces of a selection, which has no edge with more than two
/// faces: only the vertices marked in `pinched` (those with several fans) and the vertices of
/// removed faces are examined, the others hold a single fan and need no work. Removes the same
/// faces as [`enforce_manifold_keep`] (vertices are visited in the same order).
pub(super) fn enforce_manifold_pinched(
    n_vertices: usize,
    faces: &[[u32; 3]],
    rank: &[u32],
    alive: &mut [bool],
    keep: &[bool],
    pinched: Vec<bool>,
) -> usize {
    let nf = faces.len().min(alive.len());
    let bad = faces.iter().take(nf).any(|t| bad_face(n_vertices, t));
    if bad || pinched.len() != n_vertices {
        return enforce_manifold_keep(n_vertices, faces, rank, alive, keep, Crowding::Possible);
    }
    resolve_fans(n_vertices, faces, rank, alive, keep, Some(pinched))
}

fn bad_face(n_vertices: usize, t: &[u32; 3]) -> bool {
    t.iter().any(|&v| v as usize >= n_vertices) || t[0] == t[1] || t[1] == t[2] || t[0] == t[2]
}

/// Sort rank of face `f`: kept faces first, then by `rank`.
fn rank_of(rank: &[u32], keep: &[bool], f: usize) -> u64 {
    if keep.get(f).copied().unwrap_or(false) {
        0
    } else {
        rank.get(f).copied().unwrap_or(u32::MAX) as u64 + 1
    }
}

/// Faces with out-of-range or repeated indices.
fn remove_bad_faces(n_vertices: usize, faces: &[[u32; 3]], alive: &mut [bool], nf: usize) -> usize {
    let mut removed = 0usize;
    for (f, t) in faces.iter().enumerate().take(nf) {
        if alive[f] && bad_face(n_vertices, t) {
            alive[f] = false;
            removed += 1;
        }
    }
    removed
}

/// Edges with more than two faces keep their two best-ranked ones.
fn remove_crowded_edges(
    faces: &[[u32; 3]],
    rank: &[u32],
    alive: &mut [bool],
    keep: &[bool],
    nf: usize,
) -> usize {
    let mut removed = 0usize;
    let mut er: Vec<(u64, u64, u32)> = Vec::with_capacity(nf * 3);
    for (f, t) in faces.iter().enumerate().take(nf) {
        if alive[f] {
            for i in 0..3 {
                er.push((ekey(t[i], t[(i + 1) % 3]), rank_of(rank, keep, f), f as u32));
            }
        }
    }
    er.par_sort_unstable();
    let mut i = 0;
    while i < er.len() {
        let mut j = i;
        while j < er.len() && er[j].0 == er[i].0 {
            j += 1;
        }
        for r in &er[(i + 2).min(j)..j] {
            if alive[r.2 as usize] {
                alive[r.2 as usize] = false;
                removed += 1;
            }
        }
        i = j;
    }
    removed
}

/// Every vertex with several fans keeps one (see [`enforce_manifold_keep`]), visiting the
/// vertices in index order and revisiting those whose faces were removed. `maybe`: the
/// vertices that may hold several fans (each vertex of a removed face joins them); `None`: all.
fn resolve_fans(
    n_vertices: usize,
    faces: &[[u32; 3]],
    rank: &[u32],
    alive: &mut [bool],
    keep: &[bool],
    mut maybe: Option<Vec<bool>>,
) -> usize {
    let nf = faces.len().min(alive.len());
    let kept = |f: usize| keep.get(f).copied().unwrap_or(false);
    let mut removed = 0usize;
    // vertex -> faces (CSR)
    let mut start = vec![0u32; n_vertices + 1];
    for (f, t) in faces.iter().enumerate().take(nf) {
        if alive[f] {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
    }
    for v in 0..n_vertices {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut inc = vec![0u32; start[n_vertices] as usize];
    for (f, t) in faces.iter().enumerate().take(nf) {
        if alive[f] {
            for &v in t {
                inc[fill[v as usize] as usize] = f as u32;
                fill[v as usize] += 1;
            }
        }
    }
    let mut queued = vec![true; n_vertices];
    let mut work: Vec<u32> = (0..n_vertices as u32).rev().collect();
    let mut link: Vec<[u32; 2]> = Vec::new();
    let mut lf: Vec<u32> = Vec::new();
    let mut comp = Vec::new();
    let mut scratch = Vec::new();
    let mut score: Vec<(bool, usize, u64)> = Vec::new();
    while let Some(v) = work.pop() {
        queued[v as usize] = false;
        if maybe.as_ref().is_some_and(|m| !m[v as usize]) {
            continue;
        }
        link.clear();
        lf.clear();
        for &f in &inc[start[v as usize] as usize..start[v as usize + 1] as usize] {
            if alive[f as usize] {
                let t = faces[f as usize];
                let (x, y) = if t[0] == v {
                    (t[1], t[2])
                } else if t[1] == v {
                    (t[2], t[0])
                } else {
                    (t[0], t[1])
                };
                link.push([x, y]);
                lf.push(f);
            }
        }
        let (nfans, _) = fans(&link, &mut comp, &mut scratch);
        if nfans <= 1 {
            continue;
        }
        score.clear();
        score.resize(nfans, (false, 0, u64::MAX));
        for (k, &c) in comp.iter().enumerate() {
            let s = &mut score[c as usize];
            s.0 |= kept(lf[k] as usize);
            s.1 += 1;
            s.2 = s.2.min(rank_of(rank, keep, lf[k] as usize));
        }
        let mut best = 0usize;
        for (c, s) in score.iter().enumerate() {
            let b = score[best];
            if (s.0 && !b.0) || (s.0 == b.0 && (s.1 > b.1 || (s.1 == b.1 && s.2 < b.2))) {
                best = c;
            }
        }
        for (k, &c) in comp.iter().enumerate() {
            if c as usize != best && !kept(lf[k] as usize) {
                let f = lf[k] as usize;
                alive[f] = false;
                removed += 1;
                for &w in &faces[f] {
                    if let Some(m) = maybe.as_mut() {
                        m[w as usize] = true;
                    }
                    if w != v && !queued[w as usize] {
                        queued[w as usize] = true;
                        work.push(w);
                    }
                }
            }
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::super::builder::{Builder, Mode};
    use super::*;
    use rand::{Rng, SeedableRng};
    use Crowding::{Absent, Possible};

    /// Random selections with pinched vertices (lenient greedy adds on a jittered grid): the
    /// repair that visits only the pinched vertices, and the one that skips the edge sort,
    /// remove exactly the faces that the whole repair removes, with and without kept faces.
    #[test]
    fn pinched_only_and_uncrowded_repairs_match_the_whole_repair() {
        let (mut pinched_runs, mut removed_total, mut removed_after_removal) = (0, 0, 0);
        for seed in 0..40u64 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let n = 10;
            let verts: Vec<[f64; 3]> = (0..n * n)
                .map(|i| {
                    let (x, y) = ((i % n) as f64, (i / n) as f64);
                    [
                        x + rng.random_range(-0.3..0.3),
                        y + rng.random_range(-0.3..0.3),
                        0.0,
                    ]
                })
                .collect();
            let mut b = Builder::new(&verts, 1024, None);
            for _ in 0..600 {
                let a = rng.random_range(0..n * n);
                let near = |rng: &mut rand_pcg::Pcg64| {
                    let (x, y) = ((a % n) as i64, (a / n) as i64);
                    let nx = (x + rng.random_range(-2..=2)).clamp(0, n as i64 - 1);
                    let ny = (y + rng.random_range(-2..=2)).clamp(0, n as i64 - 1);
                    (ny * n as i64 + nx) as usize
                };
                let (p, q) = (near(&mut rng), near(&mut rng));
                if a != p && p != q && a != q {
                    let votes = rng.random_range(1..=3);
                    let tri = [a as u32, p as u32, q as u32];
                    let rank = b.faces.len() as u32;
                    let _ = b.try_add(tri, rank, votes, Mode::Lenient);
                }
            }
            let pinched: Vec<bool> = b.fans.iter().map(|f| f.is_pinched()).collect();
            pinched_runs += pinched.iter().any(|&p| p) as usize;
            for keep_every in [0usize, 7] {
                let keep: Vec<bool> = (0..b.faces.len())
                    .map(|f| keep_every > 0 && f % keep_every == 0)
                    .collect();
                let mut whole = vec![true; b.faces.len()];
                let mut fast = whole.clone();
                let r1 =
                    enforce_manifold_keep(n * n, &b.faces, &b.rank, &mut whole, &keep, Possible);
                let r2 = enforce_manifold_pinched(
                    n * n,
                    &b.faces,
                    &b.rank,
                    &mut fast,
                    &keep,
                    pinched.clone(),
                );
                assert_eq!(
                    (r1, &whole),
                    (r2, &fast),
                    "seed {seed}, keep every {keep_every}"
                );
                removed_total += r1;
                // and with some faces already removed (as re-meshing removes them)
                let dead_at = |f: usize| f % 5 == 3;
                let mut whole: Vec<bool> = (0..b.faces.len()).map(|f| !dead_at(f)).collect();
                let mut uncrowded = whole.clone();
                let r1 =
                    enforce_manifold_keep(n * n, &b.faces, &b.rank, &mut whole, &keep, Possible);
                let r3 =
                    enforce_manifold_keep(n * n, &b.faces, &b.rank, &mut uncrowded, &keep, Absent);
                assert_eq!((r1, &whole), (r3, &uncrowded), "seed {seed}, some removed");
                removed_after_removal += r1;
            }
        }
        assert!(
            pinched_runs > 20 && removed_total > 50 && removed_after_removal > 50,
            "{pinched_runs} {removed_total} {removed_after_removal}"
        );
    }
}
