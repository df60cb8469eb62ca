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
    enforce_manifold_keep(n_vertices, faces, rank, alive, &[])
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
) -> usize {
    let nf = faces.len().min(alive.len());
    let kept = |f: usize| keep.get(f).copied().unwrap_or(false);
    let rank_of = |f: usize| {
        if kept(f) {
            0
        } else {
            rank.get(f).copied().unwrap_or(u32::MAX) as u64 + 1
        }
    };
    let mut removed = 0usize;
    for (f, t) in faces.iter().enumerate().take(nf) {
        let bad = t.iter().any(|&v| v as usize >= n_vertices)
            || t[0] == t[1]
            || t[1] == t[2]
            || t[0] == t[2];
        if alive[f] && bad {
            alive[f] = false;
            removed += 1;
        }
    }
    // edges with more than two faces
    let mut er: Vec<(u64, u64, u32)> = Vec::with_capacity(nf * 3);
    for (f, t) in faces.iter().enumerate().take(nf) {
        if alive[f] {
            for i in 0..3 {
                er.push((ekey(t[i], t[(i + 1) % 3]), rank_of(f), f as u32));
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
    drop(er);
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
            s.2 = s.2.min(rank_of(lf[k] as usize));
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
