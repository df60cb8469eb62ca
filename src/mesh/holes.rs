//! Hole filling: boundary loops of a manifold mesh closed with well-shaped triangles.
//!
//! On an edge- and vertex-manifold mesh every boundary vertex has exactly two boundary edges,
//! so boundary loops are simple and vertex-disjoint. A loop is triangulated with vertices of the
//! loop only; no diagonal may already be an edge of the mesh and no new face may fold back onto
//! its existing neighbour, so the result stays manifold (every filled loop vertex gets a closed
//! fan). Loops up to `dp_max` edges use an O(n^3) minimum-weight triangulation (weight: sum of
//! squared edge lengths, which favours small, well-shaped triangles); longer ones (up to
//! `max_hole`) use greedy ear clipping, which stays manifold even when it stops early.

use super::geom::{cos_limit_from_deg, fold_ok, point, sum_sq_edges};
use super::manifold::ManifoldOptions;
use super::topo::{ekey, fx_map_with_capacity, FxMap};
use glam::DVec3;

/// Options of [`fill_holes`].
#[derive(Debug, Clone, PartialEq)]
pub struct HoleOptions {
    /// Longest loop (in edges) that is filled; 0 disables hole filling.
    pub max_hole: usize,
    /// Minimum opening angle (degrees) between a new face and its existing neighbour.
    pub min_dihedral_deg: f64,
    /// Loops up to this length use the exact dynamic programme, longer ones ear clipping.
    pub dp_max: usize,
}

impl HoleOptions {
    /// Longest boundary loop closed by default, here, in assembly and in `circmesh mesh
    /// --max-hole` (see bench/ for the measurement).
    pub const DEFAULT_MAX_HOLE: usize = 20;
    /// Longest loop triangulated exactly by default (the O(n^3) programme stays cheap).
    pub const DEFAULT_DP_MAX: usize = 40;
}

impl Default for HoleOptions {
    fn default() -> Self {
        Self {
            max_hole: Self::DEFAULT_MAX_HOLE,
            // one fold limit for the selected faces and the faces that fill holes between them
            min_dihedral_deg: ManifoldOptions::DEFAULT_MIN_DIHEDRAL_DEG,
            dp_max: Self::DEFAULT_DP_MAX,
        }
    }
}

/// Counters of [`fill_holes`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HoleStats {
    pub loops: usize,
    pub filled: usize,
    pub partially_filled: usize,
    pub too_large: usize,
    pub unfillable: usize,
    pub faces_added: usize,
}

/// Edge information: number of faces and the third vertex of the first face.
#[derive(Clone, Copy)]
struct EInfo {
    n: u32,
    third: u32,
}

fn edge_map(faces: &[[u32; 3]]) -> FxMap<u64, EInfo> {
    let mut m: FxMap<u64, EInfo> = fx_map_with_capacity(faces.len() * 3 / 2 + 16);
    for t in faces {
        for i in 0..3 {
            let (a, b, c) = (t[i], t[(i + 1) % 3], t[(i + 2) % 3]);
            m.entry(ekey(a, b))
                .and_modify(|e| e.n += 1)
                .or_insert(EInfo { n: 1, third: c });
        }
    }
    m
}

/// Boundary loops (vertex sequences) of a mesh. Loops through a vertex that does not have
/// exactly two boundary edges are not returned. Deterministic order.
pub fn boundary_loops(n_vertices: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let em = edge_map(faces);
    loops_from_map(n_vertices, &em)
}

fn loops_from_map(n_vertices: usize, em: &FxMap<u64, EInfo>) -> Vec<Vec<u32>> {
    let once = em.iter().filter(|(_, e)| e.n == 1).map(|(&k, _)| k);
    loops_from_boundary_edges(n_vertices, once)
}

/// [`boundary_loops`] from the edges with one face (edge keys, in any order).
pub(crate) fn loops_from_boundary_edges(
    n_vertices: usize,
    once: impl Iterator<Item = u64>,
) -> Vec<Vec<u32>> {
    let mut bedges: Vec<(u32, u32)> = Vec::new();
    for k in once {
        let (a, b) = ((k >> 32) as u32, k as u32);
        if (a as usize) < n_vertices && (b as usize) < n_vertices {
            bedges.push((a, b));
            bedges.push((b, a));
        }
    }
    bedges.sort_unstable();
    // per boundary vertex: its neighbours (valid only when exactly 2)
    let mut nbr: FxMap<u32, (u32, [u32; 2])> = fx_map_with_capacity(bedges.len() / 2 + 1);
    for &(a, b) in &bedges {
        let e = nbr.entry(a).or_insert((0, [u32::MAX; 2]));
        if e.0 < 2 {
            e.1[e.0 as usize] = b;
        }
        e.0 += 1;
    }
    let mut starts: Vec<u32> = nbr.keys().copied().collect();
    starts.sort_unstable();
    let mut visited: FxMap<u32, ()> = fx_map_with_capacity(starts.len());
    let mut loops = Vec::new();
    for s in starts {
        if visited.contains_key(&s) {
            continue;
        }
        let Some(&(cnt, nb)) = nbr.get(&s) else {
            continue;
        };
        visited.insert(s, ());
        if cnt != 2 {
            continue;
        }
        let mut lp = vec![s];
        let mut prev = s;
        let mut cur = nb[0];
        let mut ok = true;
        while cur != s {
            if visited.contains_key(&cur) {
                ok = false;
                break;
            }
            visited.insert(cur, ());
            let Some(&(c, n2)) = nbr.get(&cur) else {
                ok = false;
                break;
            };
            if c != 2 {
                ok = false;
                break;
            }
            lp.push(cur);
            let next = if n2[0] == prev { n2[1] } else { n2[0] };
            prev = cur;
            cur = next;
        }
        if ok && lp.len() >= 3 {
            loops.push(lp);
        }
    }
    loops
}

struct Filler<'a> {
    pos: &'a [[f64; 3]],
    em: FxMap<u64, EInfo>,
    cos_fold: Option<f64>,
}

impl Filler<'_> {
    fn p(&self, v: u32) -> DVec3 {
        point(self.pos, v)
    }

    /// A loop edge (x, y) may receive a new face with third vertex z.
    fn boundary_edge_ok(&self, x: u32, y: u32, z: u32) -> bool {
        match self.em.get(&ekey(x, y)) {
            Some(e) if e.n == 1 => {
                e.third != z
                    && fold_ok(
                        self.cos_fold,
                        self.p(x),
                        self.p(y),
                        self.p(e.third),
                        self.p(z),
                    )
            }
            Some(_) => false,
            None => true,
        }
    }

    fn diagonal_ok(&self, x: u32, y: u32) -> bool {
        !self.em.contains_key(&ekey(x, y))
    }

    fn weight(&self, a: u32, b: u32, c: u32) -> f64 {
        let (pa, pb, pc) = (self.p(a), self.p(b), self.p(c));
        let s = sum_sq_edges(pa, pb, pc);
        let ar = (pb - pa).cross(pc - pa).length_squared();
        if !(s.is_finite() && ar.is_finite()) || ar <= 1e-14 * s * s {
            return f64::INFINITY;
        }
        s
    }

    fn add(&mut self, tris: &[[u32; 3]], faces: &mut Vec<[u32; 3]>) {
        for t in tris {
            for i in 0..3 {
                let (a, b, c) = (t[i], t[(i + 1) % 3], t[(i + 2) % 3]);
                self.em
                    .entry(ekey(a, b))
                    .and_modify(|e| e.n += 1)
                    .or_insert(EInfo { n: 1, third: c });
            }
            faces.push(*t);
        }
    }

    /// Minimum-weight triangulation of a loop; None when no valid one exists.
    fn dp(&self, lp: &[u32]) -> Option<Vec<[u32; 3]>> {
        let n = lp.len();
        let is_loop_edge = |i: usize, j: usize| j == i + 1 || (i == 0 && j == n - 1);
        // validity of a triangle (i<j<k) given edge kinds
        let pair_ok = |i: usize, j: usize, other: usize| {
            if is_loop_edge(i, j) {
                self.boundary_edge_ok(lp[i], lp[j], lp[other])
            } else {
                self.diagonal_ok(lp[i], lp[j])
            }
        };
        let inf = f64::INFINITY;
        let mut w = vec![inf; n * n];
        let mut arg = vec![usize::MAX; n * n];
        for i in 0..n - 1 {
            w[i * n + i + 1] = 0.0;
        }
        for len in 2..n {
            for i in 0..n - len {
                let k = i + len;
                let mut best = inf;
                let mut bj = usize::MAX;
                for j in i + 1..k {
                    let base = w[i * n + j] + w[j * n + k];
                    if base >= best {
                        continue;
                    }
                    if !(pair_ok(i, j, k) && pair_ok(j, k, i) && pair_ok(i, k, j)) {
                        continue;
                    }
                    let c = base + self.weight(lp[i], lp[j], lp[k]);
                    if c < best {
                        best = c;
                        bj = j;
                    }
                }
                w[i * n + k] = best;
                arg[i * n + k] = bj;
            }
        }
        if !w[n - 1].is_finite() {
            return None;
        }
        let mut out = Vec::with_capacity(n - 2);
        let mut stack = vec![(0usize, n - 1)];
        while let Some((i, k)) = stack.pop() {
            if k <= i + 1 {
                continue;
            }
            let j = arg[i * n + k];
            if j == usize::MAX {
                return None;
            }
            out.push([lp[i], lp[j], lp[k]]);
            stack.push((i, j));
            stack.push((j, k));
        }
        Some(out)
    }

    /// Greedy ear clipping; returns the triangles (possibly a partial fill) and whether the
    /// loop was closed completely.
    fn ears(&self, lp: &[u32]) -> (Vec<[u32; 3]>, bool) {
        let mut cur: Vec<u32> = lp.to_vec();
        // Newell normal of the loop
        let mut nrm = DVec3::ZERO;
        for i in 0..cur.len() {
            let a = self.p(cur[i]);
            let b = self.p(cur[(i + 1) % cur.len()]);
            nrm.x += (a.y - b.y) * (a.z + b.z);
            nrm.y += (a.z - b.z) * (a.x + b.x);
            nrm.z += (a.x - b.x) * (a.y + b.y);
        }
        let mut out = Vec::new();
        // faces added in this fill, edge -> third vertex (to check folds between new faces)
        let mut local: FxMap<u64, u32> = fx_map_with_capacity(2 * lp.len());
        let mut new_diag: FxMap<u64, ()> = fx_map_with_capacity(2 * lp.len());
        while cur.len() > 3 {
            let m = cur.len();
            let mut best: Option<(f64, usize)> = None;
            for i in 0..m {
                let a = cur[(i + m - 1) % m];
                let v = cur[i];
                let b = cur[(i + 1) % m];
                let (pa, pv, pb) = (self.p(a), self.p(v), self.p(b));
                let turn = (pv - pa).cross(pb - pv).dot(nrm);
                if turn.is_nan() || turn <= 0.0 {
                    continue;
                }
                if !self.diagonal_ok(a, b) || new_diag.contains_key(&ekey(a, b)) {
                    continue;
                }
                if !self.side_ok(&local, a, v, b) || !self.side_ok(&local, v, b, a) {
                    continue;
                }
                let u = pa - pv;
                let w = pb - pv;
                let cosang = u.dot(w) / (u.length_squared() * w.length_squared()).sqrt();
                if !cosang.is_finite() {
                    continue;
                }
                // smallest angle first
                let score = -cosang;
                if best.is_none_or(|(s, _)| score < s) {
                    best = Some((score, i));
                }
            }
            let Some((_, i)) = best else {
                return (out, false);
            };
            let a = cur[(i + m - 1) % m];
            let v = cur[i];
            let b = cur[(i + 1) % m];
            out.push([a, v, b]);
            local.insert(ekey(a, b), v);
            new_diag.insert(ekey(a, b), ());
            cur.remove(i);
        }
        let (a, b, c) = (cur[0], cur[1], cur[2]);
        if self.side_ok(&local, a, b, c)
            && self.side_ok(&local, b, c, a)
            && self.side_ok(&local, c, a, b)
        {
            out.push([a, b, c]);
            (out, true)
        } else {
            (out, false)
        }
    }

    /// Edge (x, y) of the shrinking loop may take a new face with third vertex z: either it is
    /// an original boundary edge, or a diagonal created by an earlier ear.
    fn side_ok(&self, local: &FxMap<u64, u32>, x: u32, y: u32, z: u32) -> bool {
        match local.get(&ekey(x, y)) {
            Some(&t) => {
                t != z && fold_ok(self.cos_fold, self.p(x), self.p(y), self.p(t), self.p(z))
            }
            None => self.boundary_edge_ok(x, y, z),
        }
    }
}

/// Fills boundary loops of up to `opts.max_hole` edges. `faces` must be edge- and
/// vertex-manifold; it stays so. Returns counters.
pub fn fill_holes(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    opts: &HoleOptions,
) -> HoleStats {
    fill_holes_where(vertices, faces, opts, |_| true)
}

/// [`fill_holes`] for the loops that `accept` (given the loop's vertices) allows; the others
/// are left open and not counted. Tiled meshing uses it to close only loops whose vertices can
/// receive no more faces from tiles still to come.
pub fn fill_holes_where(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    opts: &HoleOptions,
    accept: impl Fn(&[u32]) -> bool,
) -> HoleStats {
    let mut st = HoleStats::default();
    let nv = vertices.len();
    if opts.max_hole < 3 || faces.iter().any(|t| t.iter().any(|&v| v as usize >= nv)) {
        return st;
    }
    let em = edge_map(faces);
    let mut loops = loops_from_map(vertices.len(), &em);
    loops.retain(|lp| accept(lp));
    st.loops = loops.len();
    let mut f = Filler {
        pos: vertices,
        em,
        cos_fold: cos_limit_from_deg(opts.min_dihedral_deg),
    };
    for lp in &loops {
        if lp.len() > opts.max_hole {
            st.too_large += 1;
            continue;
        }
        let tris = if lp.len() <= opts.dp_max.max(3) {
            f.dp(lp).map(|t| (t, true)).or_else(|| Some(f.ears(lp)))
        } else {
            Some(f.ears(lp))
        };
        match tris {
            Some((t, complete)) if !t.is_empty() => {
                if complete {
                    st.filled += 1;
                } else {
                    st.partially_filled += 1;
                }
                st.faces_added += t.len();
                f.add(&t, faces);
            }
            _ => st.unfillable += 1,
        }
    }
    st
}
