//! Greedy manifold selection of a triangle soup.
//!
//! 1. *Greedy pass* in priority order (votes desc, confidence desc, quality desc, key asc).
//!    A triangle is accepted when each of its edges stays at <= 2 faces, it is not a fold
//!    (opening angle at a shared edge below `min_dihedral_deg`) or a duplicate, and every
//!    vertex link stays a disjoint union of paths (several open fans are tolerated here, so
//!    growth from separate seeds is not blocked) or one single cycle (a closed fan, which then
//!    accepts nothing more). A triangle predicted by a single vertex may not start a second
//!    fan at a vertex that already has a multi-vote face (the signature of noise overlapping a
//!    confirmed surface). Each accepted face also joins an orientation union-find (with
//!    parity): a triangle whose neighbours demand contradictory windings inside one component
//!    would make the surface non-orientable (a twist) and is refused, so the output is
//!    orientable and comes out consistently wound.
//! 2. *Pinch repair*: a vertex left with several fans gets small triangles joining the end of
//!    one fan to the end of another (the common case: one missing face between two fans).
//! 3. *Resolution*: at each vertex still holding several fans, the faces of all but the
//!    largest fan are removed, iterating over the vertices touched until none is left.
//! 4. *Strict refill*: the triangles not in the mesh are offered again in priority order, now
//!    accepted only when no vertex gets a second fan.
//!
//! The output has no edge with more than two faces and no vertex with more than one fan.
//! Everything is O(F log F) with hash maps keyed by edges.

use super::geom::{cos_limit_from_deg, fold_ok, triangle_quality, P3};
use super::soup::TriangleSoup;
use super::topo::{ekey, fans, fx_map_with_capacity, FxMap};
use rayon::prelude::*;

/// Options of [`select_manifold`].
#[derive(Debug, Clone, PartialEq)]
pub struct ManifoldOptions {
    /// Refuse a triangle whose opening angle with an accepted neighbour across a shared edge is
    /// below this (degrees; 0 disables). Catches flaps folding back onto the surface.
    pub min_dihedral_deg: f64,
    /// Triangles with radius ratio (2r/R) below this are dropped; exactly degenerate triangles
    /// (quality 0 or non-finite coordinates) are always dropped.
    pub min_quality: f64,
    /// Join the fans of a pinched vertex with small new triangles before resolution.
    pub repair_pinches: bool,
    /// Minimum radius ratio of a pinch-repair triangle.
    pub pinch_min_quality: f64,
    /// Offer the rejected triangles again after resolution (strict mode).
    pub refill: bool,
}

impl Default for ManifoldOptions {
    fn default() -> Self {
        Self {
            min_dihedral_deg: 20.0,
            min_quality: 0.0,
            repair_pinches: true,
            pinch_min_quality: 0.3,
            refill: true,
        }
    }
}

/// Counters of [`select_manifold`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ManifoldStats {
    pub soup_triangles: usize,
    /// Out-of-range indices, degenerate or below `min_quality`.
    pub invalid: usize,
    pub accepted_greedy: usize,
    pub refused_edge: usize,
    pub refused_vertex: usize,
    pub refused_fold: usize,
    /// Refused because the surface would become non-orientable (a twist).
    pub refused_orientation: usize,
    pub pinch_faces: usize,
    /// Faces removed to make every vertex a single fan.
    pub removed_nonmanifold: usize,
    pub refilled: usize,
    pub faces: usize,
    /// Fixed faces that could not be seeded (see [`select_manifold_with_fixed`]; expected 0).
    pub fixed_refused: usize,
}

#[derive(Clone, Copy)]
struct EdgeSlot {
    n: u8,
    f: [u32; 2],
}

#[derive(Default, Clone)]
struct VState {
    /// Open fans as (end, end) link vertices.
    paths: Vec<[u32; 2]>,
    closed: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Mode {
    /// Several fans per vertex tolerated.
    Lenient,
    /// Never a second fan at a vertex.
    Strict,
    /// Rebuild from trusted faces: no fold test.
    Force,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Refusal {
    Edge,
    Orientation,
    Duplicate,
    Fold,
    Vertex,
}

#[derive(Clone, Copy)]
enum Plan {
    New(u32, u32),
    Extend {
        path: usize,
        old: u32,
        new: u32,
    },
    Merge {
        pa: usize,
        a: u32,
        pb: usize,
        b: u32,
    },
    Close,
}

#[inline]
fn has_directed(t: [u32; 3], x: u32, y: u32) -> bool {
    (t[0] == x && t[1] == y) || (t[1] == x && t[2] == y) || (t[2] == x && t[0] == y)
}

#[inline]
fn third(f: [u32; 3], x: u32, y: u32) -> u32 {
    f[0] ^ f[1] ^ f[2] ^ x ^ y
}

struct Builder<'a> {
    verts: &'a [P3],
    faces: Vec<[u32; 3]>,
    rank: Vec<u32>,
    edges: FxMap<u64, EdgeSlot>,
    vs: Vec<VState>,
    cos_fold: Option<f64>,
    /// Union-find over faces with orientation parity: the face's winding relative to its
    /// component's is `stored winding` flipped iff the parity to the root is 1.
    uf_parent: Vec<u32>,
    uf_par: Vec<bool>,
    /// Most votes among the faces at each vertex (drives the second-fan rule).
    vmax: Vec<u8>,
    /// Per union-find root: 0 = no fixed face in the component, 1 + b = fixed faces present,
    /// each with parity `b` to the root (they must keep their stored winding).
    uf_fixed: Vec<u8>,
    /// Faces that were given as fixed (never removed, never re-wound).
    is_fixed: Vec<bool>,
    /// Vertices that take no new face (their star is not fully known); empty: none.
    frozen: &'a [bool],
    /// Fixed faces keep their stored winding but impose none: components holding fixed faces
    /// of contradictory windings may still join (see [`select_manifold_free_winding`]).
    free_fixed: bool,
}

impl<'a> Builder<'a> {
    /// Root and parity-to-root of face `f` (with path compression).
    fn find(&mut self, f: u32) -> (u32, bool) {
        let mut path = f;
        let mut parity = false;
        while self.uf_parent[path as usize] != path {
            parity ^= self.uf_par[path as usize];
            path = self.uf_parent[path as usize];
        }
        let root = path;
        // compress
        let mut x = f;
        let mut px = parity;
        while self.uf_parent[x as usize] != x {
            let next = self.uf_parent[x as usize];
            let pn = px ^ self.uf_par[x as usize];
            self.uf_parent[x as usize] = root;
            self.uf_par[x as usize] = px;
            x = next;
            px = pn;
        }
        (root, parity)
    }

    /// Winding of face `f` consistent with its component (and with the stored winding of the
    /// component's fixed faces, when it has some).
    fn oriented(&mut self, f: u32) -> [u32; 3] {
        let (root, p) = self.find(f);
        let t = self.faces[f as usize];
        let flip = match self.uf_fixed[root as usize] {
            0 => p,
            x => p ^ (x == 2),
        };
        if flip {
            [t[0], t[2], t[1]]
        } else {
            t
        }
    }

    fn new(verts: &'a [P3], cap: usize, cos_fold: Option<f64>) -> Self {
        Self {
            verts,
            faces: Vec::with_capacity(cap),
            rank: Vec::with_capacity(cap),
            edges: fx_map_with_capacity(cap * 2 + 16),
            vs: vec![VState::default(); verts.len()],
            cos_fold,
            uf_parent: Vec::with_capacity(cap),
            uf_par: Vec::with_capacity(cap),
            vmax: vec![0; verts.len()],
            uf_fixed: Vec::with_capacity(cap),
            is_fixed: Vec::with_capacity(cap),
            frozen: &[],
            free_fixed: false,
        }
    }

    fn find_path(&self, v: u32, x: u32) -> Option<usize> {
        self.vs[v as usize]
            .paths
            .iter()
            .position(|p| p[0] == x || p[1] == x)
    }

    #[allow(clippy::too_many_arguments)]
    fn plan(
        &self,
        v: u32,
        x: u32,
        y: u32,
        dx: u8,
        dy: u8,
        mode: Mode,
        votes: u8,
    ) -> Result<Plan, Refusal> {
        let st = &self.vs[v as usize];
        if st.closed {
            return Err(Refusal::Vertex);
        }
        match (dx, dy) {
            (0, 0) => {
                // A triangle predicted by a single vertex may not start a second fan at a
                // vertex that already has a face confirmed by several of its vertices: that is
                // the signature of noise overlapping a surface (it would pinch it).
                let second_fan_ok = match mode {
                    Mode::Strict => false,
                    Mode::Lenient => votes >= 2 || self.vmax[v as usize] <= 1,
                    Mode::Force => true,
                };
                if !st.paths.is_empty() && !second_fan_ok {
                    Err(Refusal::Vertex)
                } else {
                    Ok(Plan::New(x, y))
                }
            }
            (1, 0) => self
                .find_path(v, x)
                .map(|p| Plan::Extend {
                    path: p,
                    old: x,
                    new: y,
                })
                .ok_or(Refusal::Vertex),
            (0, 1) => self
                .find_path(v, y)
                .map(|p| Plan::Extend {
                    path: p,
                    old: y,
                    new: x,
                })
                .ok_or(Refusal::Vertex),
            _ => {
                let pa = self.find_path(v, x).ok_or(Refusal::Vertex)?;
                let pb = self.find_path(v, y).ok_or(Refusal::Vertex)?;
                if pa == pb {
                    if st.paths.len() == 1 {
                        Ok(Plan::Close)
                    } else {
                        Err(Refusal::Vertex)
                    }
                } else {
                    Ok(Plan::Merge { pa, a: x, pb, b: y })
                }
            }
        }
    }

    fn apply(&mut self, v: u32, plan: Plan) {
        let st = &mut self.vs[v as usize];
        match plan {
            Plan::New(x, y) => st.paths.push([x, y]),
            Plan::Extend { path, old, new } => {
                let p = &mut st.paths[path];
                if p[0] == old {
                    p[0] = new;
                } else {
                    p[1] = new;
                }
            }
            Plan::Merge { pa, a, pb, b } => {
                let qa = st.paths[pa];
                let qb = st.paths[pb];
                let oa = if qa[0] == a { qa[1] } else { qa[0] };
                let ob = if qb[0] == b { qb[1] } else { qb[0] };
                st.paths[pa] = [oa, ob];
                st.paths.swap_remove(pb);
            }
            Plan::Close => {
                st.paths.clear();
                st.closed = true;
            }
        }
    }

    fn try_add(&mut self, tri: [u32; 3], rank: u32, votes: u8, mode: Mode) -> Result<(), Refusal> {
        self.try_add_fixed(tri, rank, votes, mode, false)
    }

    /// [`Self::try_add`]; a `fixed` face keeps its stored winding: it may not join components
    /// whose fixed faces would then need another winding, and neither may any later face.
    fn try_add_fixed(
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
        for (i, &(x, y, z)) in es.iter().enumerate() {
            if let Some(s) = self.edges.get(&ekey(x, y)) {
                if s.n >= 2 {
                    return Err(Refusal::Edge);
                }
                if s.n == 1 {
                    let w = third(self.faces[s.f[0] as usize], x, y);
                    if w == z {
                        return Err(Refusal::Duplicate);
                    }
                    if mode != Mode::Force {
                        let p = self.verts;
                        if !fold_ok(
                            self.cos_fold,
                            p[x as usize],
                            p[y as usize],
                            p[w as usize],
                            p[z as usize],
                        ) {
                            return Err(Refusal::Fold);
                        }
                    }
                }
                cnt[i] = s.n;
            }
        }
        // orientation: the new face must traverse each shared edge opposite to its neighbour
        let mut joins: [(u32, bool); 3] = [(u32::MAX, false); 3];
        let mut nj = 0;
        for (i, &(x, y, _)) in es.iter().enumerate() {
            if cnt[i] != 1 {
                continue;
            }
            let Some(g) = self.edges.get(&ekey(x, y)).map(|s| s.f[0]) else {
                continue;
            };
            let (root, pg) = self.find(g);
            let s_fwd = has_directed(self.faces[g as usize], x, y) ^ pg;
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
        // fixed faces: the parity of every fixed face of the merged component to its root
        // must agree (their windings cannot change)
        let q1 = if nj == 0 { false } else { joins[0].1 };
        let mut fb: Option<bool> = (fixed && !self.free_fixed).then_some(q1);
        for &(r, q) in &joins[..nj] {
            let x = self.uf_fixed[r as usize];
            if x != 0 {
                let rel = (x == 2) ^ q1 ^ q;
                match fb {
                    Some(b) if b != rel => return Err(Refusal::Orientation),
                    _ => fb = Some(rel),
                }
            }
        }
        // vertex a: link (b, c): deg(b)=cnt[ab], deg(c)=cnt[ca]
        let pa = self.plan(a, b, c, cnt[0], cnt[2], mode, votes)?;
        let pb = self.plan(b, c, a, cnt[1], cnt[0], mode, votes)?;
        let pc = self.plan(c, a, b, cnt[2], cnt[1], mode, votes)?;
        self.apply(a, pa);
        self.apply(b, pb);
        self.apply(c, pc);
        for v in tri {
            let m = &mut self.vmax[v as usize];
            *m = (*m).max(votes);
        }
        let fid = self.faces.len() as u32;
        self.faces.push(tri);
        self.rank.push(rank);
        self.is_fixed.push(fixed);
        self.uf_fixed.push(0);
        let fcode = fb.map_or(0, |b| 1 + b as u8);
        if nj == 0 {
            self.uf_fixed[fid as usize] = fcode;
        } else {
            self.uf_fixed[joins[0].0 as usize] = fcode;
        }
        if nj == 0 {
            self.uf_parent.push(fid);
            self.uf_par.push(false);
        } else {
            let (r1, q1) = joins[0];
            self.uf_parent.push(r1);
            self.uf_par.push(q1);
            for &(r2, q2) in &joins[1..nj] {
                self.uf_parent[r2 as usize] = r1;
                self.uf_par[r2 as usize] = q1 ^ q2;
            }
        }
        for &(x, y, _) in &es {
            let s = self.edges.entry(ekey(x, y)).or_insert(EdgeSlot {
                n: 0,
                f: [u32::MAX; 2],
            });
            s.f[s.n as usize] = fid;
            s.n += 1;
        }
        Ok(())
    }

    /// Unites the orientation components of the fixed faces of each group (the first faces of
    /// the builder, `fixed_of[i]` being the fixed index of face i): their stored windings are
    /// consistent within a group. A contradiction (none expected) is left unjoined.
    fn join_groups(&mut self, fixed_of: &[u32], group: &[u32]) {
        let mut first: FxMap<u32, u32> = fx_map_with_capacity(16);
        for (f, &i) in fixed_of.iter().enumerate() {
            let g = group.get(i as usize).copied().unwrap_or(u32::MAX);
            let h = *first.entry(g).or_insert(f as u32);
            let (rf, pf) = self.find(f as u32);
            let (rh, ph) = self.find(h);
            if rf != rh {
                self.uf_parent[rf as usize] = rh;
                self.uf_par[rf as usize] = pf ^ ph;
            }
        }
    }

    /// Joins the fans of pinched vertices with small triangles. Returns faces added.
    fn repair_pinches(&mut self, min_q: f64) -> usize {
        let mut work: Vec<u32> = (0..self.vs.len() as u32)
            .rev()
            .filter(|&v| self.vs[v as usize].paths.len() > 1)
            .collect();
        let budget = self.faces.len() + self.vs.len();
        let mut added = 0usize;
        let mut cands: Vec<(f64, [u32; 3])> = Vec::new();
        while let Some(v) = work.pop() {
            while self.vs[v as usize].paths.len() > 1 && added < budget {
                cands.clear();
                let paths = &self.vs[v as usize].paths;
                for (i, pi) in paths.iter().enumerate() {
                    for pj in paths.iter().skip(i + 1) {
                        for &x in pi {
                            for &y in pj {
                                let q = triangle_quality(
                                    self.verts[v as usize],
                                    self.verts[x as usize],
                                    self.verts[y as usize],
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
                            if self.vs[w as usize].paths.len() > 1 {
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

/// Selects an edge- and vertex-manifold, orientable subset of the soup (plus a few pinch-repair
/// triangles). Returns the faces, consistently wound within each component, and counters.
pub fn select_manifold(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    opts: &ManifoldOptions,
) -> (Vec<[u32; 3]>, ManifoldStats) {
    select_manifold_with_fixed(vertices, soup, &[], &[], opts)
}

/// [`select_manifold`] around faces that are already final (`fixed`: e.g. the faces of a
/// neighbouring tile that was finalised earlier). The fixed faces must be edge- and
/// vertex-manifold and consistently wound together; they seed the edge, vertex-fan and
/// orientation state, are never removed and keep their winding, and a soup triangle equal to a
/// fixed face is a duplicate. Returns only the new faces (wound consistently with the fixed
/// ones); `stats.faces` counts them, `stats.fixed_refused` the fixed faces that could not be
/// seeded (0 when the fixed faces are manifold). Vertices with `frozen[v]` (e.g. those whose
/// fixed faces were not all passed) receive no new face, soup or pinch repair.
pub fn select_manifold_with_fixed(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    fixed: &[[u32; 3]],
    frozen: &[bool],
    opts: &ManifoldOptions,
) -> (Vec<[u32; 3]>, ManifoldStats) {
    let (sel, stats) = select_core(vertices, soup, fixed, None, frozen, opts);
    let faces = sel
        .faces
        .into_iter()
        .filter(|f| f.fixed.is_none())
        .map(|f| f.tri)
        .collect();
    (faces, stats)
}

/// One face of a [`FreeWinding`] selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelledFace {
    /// Wound consistently with its component (for fixed faces: the stored winding, possibly
    /// flipped; see `flipped`).
    pub tri: [u32; 3],
    /// Orientation component (faces with equal labels are wound consistently together).
    pub label: u32,
    /// Index into the `fixed` slice, for fixed faces.
    pub fixed: Option<u32>,
    /// For fixed faces: `tri` is the stored winding reversed.
    pub flipped: bool,
}

/// Result of [`select_manifold_free_winding`]: fixed faces first, then the new ones.
#[derive(Debug, Clone, Default)]
pub struct FreeWinding {
    pub faces: Vec<LabelledFace>,
}

/// [`select_manifold_with_fixed`] where the fixed faces' windings bind only within a group: a
/// new face may join fixed faces of different `fixed_group`s whose stored windings disagree
/// (e.g. two fragments a neighbouring tile wound independently, which this selection
/// connects), while the fixed faces of one group count as one consistently wound component. Every face comes back wound
/// consistently within its orientation component, with the component's label; a fixed face
/// says whether that is its stored winding reversed, so the caller can flip whole fragments
/// later. Topology (which faces are selected) is unaffected by windings.
pub fn select_manifold_free_winding(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    fixed: &[[u32; 3]],
    fixed_group: &[u32],
    frozen: &[bool],
    opts: &ManifoldOptions,
) -> (FreeWinding, ManifoldStats) {
    select_core(vertices, soup, fixed, Some(fixed_group), frozen, opts)
}

/// `groups`: `None` keeps every fixed face's winding; `Some(g)` frees them across groups.
fn select_core(
    vertices: &[[f64; 3]],
    soup: &TriangleSoup,
    fixed: &[[u32; 3]],
    groups: Option<&[u32]>,
    frozen: &[bool],
    opts: &ManifoldOptions,
) -> (FreeWinding, ManifoldStats) {
    let free_fixed = groups.is_some();
    let nv = vertices.len();
    let tris = &soup.triangles;
    let mut stats = ManifoldStats {
        soup_triangles: tris.len(),
        ..Default::default()
    };
    let min_q = if opts.min_quality.is_finite() {
        opts.min_quality.max(0.0)
    } else {
        0.0
    };
    // shape quality; -1 marks invalid triangles (bad index, degenerate, below min_quality)
    let quality: Vec<f64> = tris
        .par_iter()
        .map(|t| {
            if t.key.iter().any(|&v| v as usize >= nv) {
                return -1.0;
            }
            let q = triangle_quality(
                vertices[t.key[0] as usize],
                vertices[t.key[1] as usize],
                vertices[t.key[2] as usize],
            );
            if q > 0.0 && q >= min_q {
                q
            } else {
                -1.0
            }
        })
        .collect();
    // Priority as one sortable integer: votes desc, confidence desc, quality desc (as f32),
    // then index asc (the soup is sorted by key, so this is key asc).
    let ord_f32 = |x: f32| {
        let b = x.to_bits();
        if b >> 31 == 1 {
            !b
        } else {
            b | 0x8000_0000
        }
    };
    let mut prio: Vec<u128> = tris
        .par_iter()
        .enumerate()
        .filter(|(i, _)| quality[*i] > 0.0)
        .map(|(i, t)| {
            let v = 3u128 - t.votes.min(3) as u128;
            let c = !ord_f32(t.confidence) as u128;
            let q = !ord_f32(quality[i] as f32) as u128;
            (v << 96) | (c << 64) | (q << 32) | i as u128
        })
        .collect();
    stats.invalid = tris.len() - prio.len();
    prio.par_sort_unstable();
    let order: Vec<u32> = prio.iter().map(|&p| p as u32).collect();
    drop(prio);
    let cos_fold = cos_limit_from_deg(opts.min_dihedral_deg);
    let mut b = Builder::new(
        vertices,
        order.len().min(4 * nv + 16) + fixed.len(),
        cos_fold,
    );
    b.frozen = frozen;
    b.free_fixed = free_fixed;
    // fixed index of each face of `b` (u32::MAX: a new face)
    let mut fixed_of: Vec<u32> = Vec::with_capacity(fixed.len());
    for (i, t) in fixed.iter().enumerate() {
        let ok = t.iter().all(|&v| (v as usize) < nv)
            && b.try_add_fixed(*t, u32::MAX, 3, Mode::Force, true).is_ok();
        if ok {
            fixed_of.push(i as u32);
        } else {
            stats.fixed_refused += 1;
        }
    }
    if let Some(g) = groups {
        b.join_groups(&fixed_of, g);
    }
    for (r, &i) in order.iter().enumerate() {
        let t = &tris[i as usize];
        match b.try_add(t.key, r as u32, t.votes, Mode::Lenient) {
            Ok(()) => stats.accepted_greedy += 1,
            Err(Refusal::Edge) | Err(Refusal::Duplicate) => stats.refused_edge += 1,
            Err(Refusal::Fold) => stats.refused_fold += 1,
            Err(Refusal::Vertex) => stats.refused_vertex += 1,
            Err(Refusal::Orientation) => stats.refused_orientation += 1,
        }
    }
    if opts.repair_pinches {
        stats.pinch_faces = b.repair_pinches(opts.pinch_min_quality);
    }
    let pinched = b.vs.iter().any(|s| s.paths.len() > 1);
    let faces = std::mem::take(&mut b.faces);
    let rank = std::mem::take(&mut b.rank);
    let is_fixed = std::mem::take(&mut b.is_fixed);
    let mut out = FreeWinding::default();
    if pinched || opts.refill {
        let mut alive = vec![true; faces.len()];
        if pinched {
            stats.removed_nonmanifold =
                enforce_manifold_keep(nv, &faces, &rank, &mut alive, &is_fixed);
        }
        // rebuild from the surviving faces (fixed ones first: they come first in `faces`)
        let mut b2 = Builder::new(vertices, faces.len() + 16, cos_fold);
        b2.frozen = frozen;
        b2.free_fixed = free_fixed;
        let mut used = vec![false; order.len()];
        let mut fixed_of2: Vec<u32> = Vec::with_capacity(fixed_of.len());
        for (f, t) in faces.iter().enumerate() {
            if alive[f]
                && b2
                    .try_add_fixed(*t, rank[f], 3, Mode::Force, is_fixed[f])
                    .is_ok()
            {
                if is_fixed[f] {
                    fixed_of2.push(fixed_of[f]);
                } else if let Some(u) = used.get_mut(rank[f] as usize) {
                    *u = true;
                }
            }
        }
        if let Some(g) = groups {
            b2.join_groups(&fixed_of2, g);
        }
        if opts.refill {
            for (r, &i) in order.iter().enumerate() {
                let t = &tris[i as usize];
                if !used[r] && b2.try_add(t.key, r as u32, t.votes, Mode::Strict).is_ok() {
                    stats.refilled += 1;
                }
            }
        }
        labelled_faces(&mut b2, &fixed_of2, &mut out);
    } else {
        let mut b = b;
        b.faces = faces;
        b.is_fixed = is_fixed;
        labelled_faces(&mut b, &fixed_of, &mut out);
    }
    stats.faces = out.faces.iter().filter(|f| f.fixed.is_none()).count();
    (out, stats)
}

/// The faces of `b` with their orientation components; `fixed_of[i]` is the fixed index of
/// the i-th fixed face of `b`.
fn labelled_faces(b: &mut Builder, fixed_of: &[u32], out: &mut FreeWinding) {
    let mut next_fixed = 0;
    out.faces.reserve(b.faces.len());
    for f in 0..b.faces.len() as u32 {
        let tri = b.oriented(f);
        let (label, _) = b.find(f);
        let fixed = b.is_fixed[f as usize].then(|| {
            next_fixed += 1;
            fixed_of[next_fixed - 1]
        });
        out.faces.push(LabelledFace {
            tri,
            label,
            fixed,
            flipped: fixed.is_some() && tri != b.faces[f as usize],
        });
    }
}
