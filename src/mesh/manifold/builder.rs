//! The incremental state of a selection: accepted faces, the faces on each edge, the fans at
//! each vertex and the orientation components. [`Builder::try_add`] accepts a triangle only
//! when the mesh stays edge-manifold, fold-free, orientable and within the fan rule of its
//! [`Mode`].

use super::edge_table::{prefetch_item, EdgeTable};
use super::fans::VertexFans;
use super::winding::WindingForest;
use crate::mesh::geom::{fold_ok, opening_cos, point, triangle_quality};
use crate::mesh::topo::{fx_map_with_capacity, FxMap};

/// Which fans a new face may create.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Mode {
    /// Several fans per vertex tolerated.
    Lenient,
    /// Never a second fan at a vertex.
    Strict,
    /// Rebuild from trusted faces: no fold test.
    Force,
}

/// Why a triangle was refused.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Refusal {
    Edge,
    Orientation,
    /// Folds sharper than `cos_defer` against an accepted neighbour: offered again later.
    Defer,
    Duplicate,
    Fold,
    Vertex,
}

/// Two orientation components (smaller root first) and the relative parity a face gives them.
pub(super) type JoinParity = (u32, u32, bool);

#[inline]
fn has_directed(t: [u32; 3], x: u32, y: u32) -> bool {
    (t[0] == x && t[1] == y) || (t[1] == x && t[2] == y) || (t[2] == x && t[0] == y)
}

#[derive(Clone)]
pub(super) struct Builder<'a> {
    verts: &'a [[f64; 3]],
    pub(super) faces: Vec<[u32; 3]>,
    /// Priority rank of each face (`u32::MAX` for pinch repairs).
    pub(super) rank: Vec<u32>,
    edges: EdgeTable,
    pub(super) fans: Vec<VertexFans>,
    cos_fold: Option<f64>,
    /// A face whose opening angle against an accepted neighbour is sharper than this is
    /// refused with [`Refusal::Defer`], to be offered after the smoother ones (see
    /// `deferred`); `None`: no such rule.
    pub(super) cos_defer: Option<f64>,
    winding: WindingForest,
    /// Faces that were given as fixed (never removed, never re-wound).
    pub(super) is_fixed: Vec<bool>,
    /// Vertices that take no new face (their star is not fully known); empty: none.
    pub(super) frozen: &'a [bool],
    /// Fixed faces keep their stored winding but impose none: components holding fixed faces
    /// of contradictory windings may still join (see `select_manifold_free_winding`).
    pub(super) free_fixed: bool,
}

impl<'a> Builder<'a> {
    pub(super) fn new(verts: &'a [[f64; 3]], cap: usize, cos_fold: Option<f64>) -> Self {
        Self {
            verts,
            faces: Vec::with_capacity(cap),
            rank: Vec::with_capacity(cap),
            // `cap` bounds the faces; about half of them are accepted, with 1.5 edges each
            edges: EdgeTable::with_capacity(cap + 16),
            fans: vec![VertexFans::default(); verts.len()],
            cos_fold,
            cos_defer: None,
            winding: WindingForest::with_capacity(cap),
            is_fixed: Vec::with_capacity(cap),
            frozen: &[],
            free_fixed: false,
        }
    }

    /// Asks the CPU to fetch what offering `tri` will read (the slots of its edges, the fans
    /// and coordinates of its vertices). Faces are offered in priority order, which jumps
    /// all over the vertex set: without this the selection waits on these reads.
    #[inline]
    pub(super) fn prefetch(&self, tri: [u32; 3]) {
        let [a, b, c] = tri;
        self.edges.prefetch(a, b);
        self.edges.prefetch(b, c);
        self.edges.prefetch(c, a);
        for v in tri {
            prefetch_item(&self.fans, v as usize);
            prefetch_item(self.verts, v as usize);
        }
    }

    /// Orientation component of face `f` (faces with one label are wound consistently).
    pub(super) fn component(&mut self, f: u32) -> u32 {
        self.winding.find(f).0
    }

    /// Winding of face `f` consistent with its component (and with the stored winding of the
    /// component's fixed faces, when it has some).
    pub(super) fn oriented(&mut self, f: u32) -> [u32; 3] {
        let t = self.faces[f as usize];
        if self.winding.flip(f) {
            [t[0], t[2], t[1]]
        } else {
            t
        }
    }

    /// Whether a face with `votes` touching none of `v`'s fans may start another one there.
    fn second_fan_ok(&self, v: u32, mode: Mode, votes: u8) -> bool {
        match mode {
            Mode::Strict => false,
            // A triangle predicted by a single vertex may not start a second fan at a vertex
            // that already has a face confirmed by several of its vertices: that is the
            // signature of noise overlapping a surface (it would pinch it).
            Mode::Lenient => votes >= 2 || self.fans[v as usize].max_votes <= 1,
            Mode::Force => true,
        }
    }

    pub(super) fn try_add(
        &mut self,
        tri: [u32; 3],
        rank: u32,
        votes: u8,
        mode: Mode,
    ) -> Result<(), Refusal> {
        self.try_add_fixed(tri, rank, votes, mode, false)
    }

    /// [`Self::try_add`]; a `fixed` face keeps its stored winding: it may not join components
    /// whose fixed faces would then need another winding, and neither may any later face.
    pub(super) fn try_add_fixed(
        &mut self,
        tri: [u32; 3],
        rank: u32,
        votes: u8,
        mode: Mode,
        fixed: bool,
    ) -> Result<(), Refusal> {
        let [a, b, c] = tri;
        if !fixed
            && !self.frozen.is_empty()
            && tri
                .iter()
                .any(|&v| self.frozen.get(v as usize).copied().unwrap_or(false))
        {
            return Err(Refusal::Vertex);
        }
        let es = [(a, b, c), (b, c, a), (c, a, b)];
        let mut cnt = [0u8; 3];
        // the face on each edge that has one (looked up once)
        let mut on_edge = [u32::MAX; 3];
        // whether that face traverses the edge as (x, y)
        let mut first_runs = [false; 3];
        // cosine of the sharpest opening angle against a neighbour (for `cos_defer`)
        let mut sharpest = f64::NEG_INFINITY;
        for (i, &(x, y, z)) in es.iter().enumerate() {
            if let Some(s) = self.edges.get(x, y) {
                let n = s.n();
                if n >= 2 {
                    return Err(Refusal::Edge);
                }
                if n == 1 {
                    let w = s.w;
                    if w == z {
                        return Err(Refusal::Duplicate);
                    }
                    if mode != Mode::Force {
                        let p = self.verts;
                        let (px, py, pw, pz) = (point(p, x), point(p, y), point(p, w), point(p, z));
                        if !fold_ok(self.cos_fold, px, py, pw, pz) {
                            return Err(Refusal::Fold);
                        }
                        if self.cos_defer.is_some() {
                            sharpest = sharpest.max(opening_cos(px, py, pw, pz));
                        }
                    }
                }
                cnt[i] = n;
                on_edge[i] = s.first();
                first_runs[i] = s.first_runs(x, y);
            }
        }
        // orientation: the new face must traverse each shared edge opposite to its neighbour
        let mut joins: [(u32, bool); 3] = [(u32::MAX, false); 3];
        let mut nj = 0;
        for (i, &(x, y, _)) in es.iter().enumerate() {
            if cnt[i] != 1 {
                continue;
            }
            let g = on_edge[i];
            let (root, pg) = self.winding.find(g);
            let s_fwd = first_runs[i] ^ pg;
            let d = has_directed(tri, x, y);
            let q = d ^ !s_fwd;
            if let Some(&(_, q0)) = joins[..nj].iter().find(|j| j.0 == root) {
                if q0 != q && !(fixed && self.free_fixed) {
                    return Err(Refusal::Orientation);
                }
                continue;
            }
            joins[nj] = (root, q);
            nj += 1;
        }
        if let Some(lim) = self.cos_defer {
            if sharpest > lim {
                return Err(Refusal::Defer);
            }
        }
        // fixed faces: the parity of every fixed face of the merged component to its root
        // must agree (their windings cannot change)
        let q1 = if nj == 0 { false } else { joins[0].1 };
        let mut fb: Option<bool> = (fixed && !self.free_fixed).then_some(q1);
        for &(r, q) in &joins[..nj] {
            let x = self.winding.fixed_code(r);
            if x != 0 {
                let rel = (x == 2) ^ q1 ^ q;
                match fb {
                    Some(b) if b != rel => return Err(Refusal::Orientation),
                    _ => fb = Some(rel),
                }
            }
        }
        // vertex a: link (b, c): deg(b)=cnt[ab], deg(c)=cnt[ca]
        let plan = |v: u32, x: u32, y: u32, dx: u8, dy: u8| {
            let second_fan_ok = self.second_fan_ok(v, mode, votes);
            self.fans[v as usize]
                .plan(x, y, dx, dy, second_fan_ok)
                .ok_or(Refusal::Vertex)
        };
        let pa = plan(a, b, c, cnt[0], cnt[2])?;
        let pb = plan(b, c, a, cnt[1], cnt[0])?;
        let pc = plan(c, a, b, cnt[2], cnt[1])?;
        self.fans[a as usize].apply(pa);
        self.fans[b as usize].apply(pb);
        self.fans[c as usize].apply(pc);
        for v in tri {
            let m = &mut self.fans[v as usize].max_votes;
            *m = (*m).max(votes);
        }
        let fid = self.faces.len() as u32;
        self.faces.push(tri);
        self.rank.push(rank);
        self.is_fixed.push(fixed);
        self.winding
            .push(&joins[..nj], fb.map_or(0, |b| 1 + b as u8));
        for &(x, y, z) in &es {
            self.edges.add(x, y, z, fid);
        }
        Ok(())
    }

    /// The two orientation components `tri` would join through its shared edges (smaller root
    /// first) and the relative parity it would give them; `None` when it joins fewer than two
    /// or an edge of it is full.
    pub(super) fn join_parity(&mut self, tri: [u32; 3]) -> Option<JoinParity> {
        let [a, b, c] = tri;
        let mut first: Option<(u32, bool)> = None;
        for (x, y) in [(a, b), (b, c), (c, a)] {
            let Some(s) = self.edges.get(x, y) else {
                continue;
            };
            if s.n() != 1 {
                return None;
            }
            let g = s.first();
            let (root, pg) = self.winding.find(g);
            // as in `try_add_fixed`: parity of the new face to the root through this edge
            let q = has_directed(tri, x, y) ^ !(s.first_runs(x, y) ^ pg);
            match first {
                None => first = Some((root, q)),
                Some((r0, q0)) if r0 != root => {
                    let (lo, hi) = if r0 < root { (r0, root) } else { (root, r0) };
                    return Some((lo, hi, q0 ^ q));
                }
                Some(_) => {}
            }
        }
        None
    }

    /// Unites the orientation components of the fixed faces of each group (the first faces of
    /// the builder, `fixed_of[i]` being the fixed index of face i): their stored windings are
    /// consistent within a group. A contradiction (none expected) is left unjoined.
    pub(super) fn join_groups(&mut self, fixed_of: &[u32], group: &[u32]) {
        let mut first: FxMap<u32, u32> = fx_map_with_capacity(16);
        for (f, &i) in fixed_of.iter().enumerate() {
            let g = group.get(i as usize).copied().unwrap_or(u32::MAX);
            let h = *first.entry(g).or_insert(f as u32);
            let (rf, pf) = self.winding.find(f as u32);
            let (rh, ph) = self.winding.find(h);
            if rf != rh {
                self.winding.link_roots(rf, rh, pf ^ ph);
            }
        }
    }

    /// Joins the fans of pinched vertices with small triangles. Returns faces added.
    pub(super) fn repair_pinches(&mut self, min_q: f64) -> usize {
        let mut work: Vec<u32> = (0..self.fans.len() as u32)
            .rev()
            .filter(|&v| self.fans[v as usize].is_pinched())
            .collect();
        let budget = self.faces.len() + self.fans.len();
        let mut added = 0usize;
        let mut cands: Vec<(f64, [u32; 3])> = Vec::new();
        while let Some(v) = work.pop() {
            while self.fans[v as usize].is_pinched() && added < budget {
                cands.clear();
                let paths = &self.fans[v as usize].paths;
                for (i, pi) in paths.iter().enumerate() {
                    for pj in paths.iter().skip(i + 1) {
                        for &x in pi {
                            for &y in pj {
                                let q = triangle_quality(
                                    point(self.verts, v),
                                    point(self.verts, x),
                                    point(self.verts, y),
                                );
                                if q >= min_q {
                                    cands.push((q, [v, x, y]));
                                }
                            }
                        }
                    }
                }
                cands.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
                let mut ok = false;
                for &(_, tri) in cands.iter() {
                    if self.try_add(tri, u32::MAX, 1, Mode::Lenient).is_ok() {
                        ok = true;
                        added += 1;
                        for &w in &tri[1..] {
                            if self.fans[w as usize].is_pinched() {
                                work.push(w);
                            }
                        }
                        break;
                    }
                }
                if !ok {
                    break;
                }
            }
        }
        added
    }
}
