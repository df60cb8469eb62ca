//! Consistent face orientation per connected component (BFS over edge adjacency).

use super::geom::point;
use super::topo::ekey;
use glam::DVec3;
use rayon::prelude::*;

/// Counters of [`orient_faces`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OrientStats {
    /// Edge-connected components (through edges with exactly two faces).
    pub components: usize,
    /// Components where no consistent orientation exists (e.g. a Möbius strip). Their faces
    /// keep the BFS orientation: consistent everywhere except across a seam of edges.
    pub non_orientable: usize,
    /// Closed orientable components flipped so that their signed volume is positive.
    pub flipped_outward: usize,
    /// Faces whose winding was reversed.
    pub flipped_faces: usize,
}

#[inline]
fn has_directed(t: [u32; 3], x: u32, y: u32) -> bool {
    (t[0] == x && t[1] == y) || (t[1] == x && t[2] == y) || (t[2] == x && t[0] == y)
}

/// Orients faces consistently within each edge-connected component (only edges with exactly
/// two faces connect). With `outward`, each closed orientable component is turned so that its
/// signed volume is positive (normals point outwards).
pub fn orient_faces(vertices: &[[f64; 3]], faces: &mut [[u32; 3]], outward: bool) -> OrientStats {
    let nf = faces.len();
    let mut st = OrientStats::default();
    let mut er: Vec<(u64, u32)> = faces
        .par_iter()
        .enumerate()
        .flat_map_iter(|(f, t)| (0..3).map(move |i| (ekey(t[i], t[(i + 1) % 3]), f as u32)))
        .collect();
    er.par_sort_unstable();
    let mut adj = vec![[u32::MAX; 3]; nf];
    let mut boundary = vec![false; nf];
    let slot = |t: [u32; 3], k: u64| (0..3).find(|&i| ekey(t[i], t[(i + 1) % 3]) == k);
    let mut i = 0;
    while i < er.len() {
        let mut j = i;
        while j < er.len() && er[j].0 == er[i].0 {
            j += 1;
        }
        if j - i == 2 {
            let (f, g) = (er[i].1, er[i + 1].1);
            if let Some(s) = slot(faces[f as usize], er[i].0) {
                adj[f as usize][s] = g;
            }
            if let Some(s) = slot(faces[g as usize], er[i].0) {
                adj[g as usize][s] = f;
            }
        } else {
            for r in &er[i..j] {
                boundary[r.1 as usize] = true;
            }
        }
        i = j;
    }
    drop(er);
    let mut seen = vec![false; nf];
    let mut flipped = vec![false; nf];
    let mut queue: Vec<u32> = Vec::new();
    let mut comp: Vec<u32> = Vec::new();
    for seed in 0..nf {
        if seen[seed] {
            continue;
        }
        st.components += 1;
        seen[seed] = true;
        queue.clear();
        comp.clear();
        queue.push(seed as u32);
        let mut orientable = true;
        let mut closed = true;
        let mut qi = 0;
        while qi < queue.len() {
            let f = queue[qi] as usize;
            qi += 1;
            comp.push(f as u32);
            closed &= !boundary[f];
            let t = faces[f];
            for &g in &adj[f] {
                if g == u32::MAX {
                    closed = false;
                    continue;
                }
                let g = g as usize;
                // the shared edge, in f's current winding (slots refer to the input winding)
                let Some((x, y)) = (0..3)
                    .map(|i| (t[i], t[(i + 1) % 3]))
                    .find(|&(x, y)| faces[g].contains(&x) && faces[g].contains(&y))
                else {
                    continue;
                };
                let same = has_directed(faces[g], x, y);
                if !seen[g] {
                    seen[g] = true;
                    if same {
                        faces[g].swap(1, 2);
                        flipped[g] = !flipped[g];
                    }
                    queue.push(g as u32);
                } else if same {
                    orientable = false;
                }
            }
        }
        if !orientable {
            st.non_orientable += 1;
            continue;
        }
        let in_range = comp.iter().all(|&f| {
            faces[f as usize]
                .iter()
                .all(|&v| (v as usize) < vertices.len())
        });
        if outward && closed && in_range {
            let mut c = DVec3::ZERO;
            let mut n = 0.0f64;
            for &f in &comp {
                for &v in &faces[f as usize] {
                    c += point(vertices, v);
                    n += 1.0;
                }
            }
            let c = c / n;
            let mut vol = 0.0f64;
            for &f in &comp {
                let [a, b, d] = faces[f as usize].map(|v| point(vertices, v) - c);
                vol += a.dot(b.cross(d));
            }
            if vol < 0.0 {
                st.flipped_outward += 1;
                for &f in &comp {
                    faces[f as usize].swap(1, 2);
                    flipped[f as usize] = !flipped[f as usize];
                }
            }
        }
    }
    st.flipped_faces = flipped.iter().filter(|&&b| b).count();
    st
}
