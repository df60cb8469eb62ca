//! Finishing the surface where the detector left it open, after the confident selection:
//! 1. *second chance*: the detector's triangles below the confidence threshold, offered for
//!    the open region only (all three vertices open);
//! 2. *geometric proposals* ([`super::proposals`]) around every vertex whose fan is not closed,
//!    in rounds until a round adds nothing;
//! 3. *cracks* ([`super::cracks`]): long boundary loops whose sides lie close are cut by
//!    proposals across them with a wider radius; hole filling then closes what is left of them
//!    whatever its length (near-planar ones), while openings keep their borders.
//!
//! Every stage adds faces through [`extend_manifold`] (the selection's rules: edge- and
//! vertex-manifold, orientable, no folds) and never removes one, so each face has one source.

use super::cracks::{long_loops, zipper_candidates, Boundary, CrackOptions};
use super::edges::FaceEdges;
use super::extend::{extend_manifold_indexed, retain_open};
use super::geom::point;
use super::holes::loops_from_boundary_edges;
use super::manifold::{ManifoldOptions, ManifoldStats};
use super::proposals::{propose, PointIndex, ProposalOptions};
use super::remesh::{remesh_around, Marks, Snapshot};
use super::shadows::ShadowOptions;
use super::soup::TriangleSoup;

/// Which offered triangles a stage may add (a tile adds only the triangles it owns, see
/// `tiling::finalise`); `None` accepts every one.
pub type Accept<'a> = Option<&'a (dyn Fn([u32; 3]) -> bool + Sync)>;

/// What a stage works within besides the selection rules: all defaults in memory; a tile
/// (`tiling::finalise`) sees only part of the mesh.
#[derive(Clone, Copy, Default)]
pub struct Scope<'a> {
    /// Which offered triangles may be added.
    pub accept: Accept<'a>,
    /// Orientation group of each of the first faces given (`u32::MAX`: none), for faces tied
    /// together outside them (see [`extend_manifold`]); they must be wound consistently within
    /// each. While it is set, crack erosion (which removes faces) runs only when `keep` is set
    /// too, and never removes the faces `keep` marks.
    pub groups: Option<&'a [u32]>,
    /// Which of the first faces given no stage may remove (a tile: the final faces of earlier
    /// tiles and the competitors it accepted, which other tiles decide).
    pub keep: Option<&'a [bool]>,
    /// Vertices whose faces are all known, the only ones that measure a loop (see
    /// [`classify_loop`]); `None`: all.
    pub measured: Option<&'a [bool]>,
    /// Vertices `accept` may take (`None`: all): every vertex of an accepted triangle must be
    /// one, so proposals seeded anywhere else are left out unseen (a proposal holds its seed).
    /// Around a part of the mesh, most open vertices are on its cut and cannot take faces.
    pub seedable: Option<&'a [bool]>,
}

impl Scope<'_> {
    /// Drops the triangles of `soup` that `accept` refuses.
    fn retain_accepted(&self, soup: &mut TriangleSoup) {
        if let Some(a) = self.accept {
            soup.triangles.retain(|t| a(t.key));
        }
    }

    fn extend(
        &self,
        vertices: &[[f64; 3]],
        faces: &mut Vec<[u32; 3]>,
        edges: &mut FaceEdges,
        extra: &TriangleSoup,
        mopts: &ManifoldOptions,
    ) -> ManifoldStats {
        extend_manifold_indexed(vertices, faces, edges, extra, mopts, self.groups)
    }
}

/// Source tags of faces (see [`super::FaceSources`]).
pub const CONFIDENT: u8 = 0;
pub const SECOND_CHANCE: u8 = 1;
pub const GEOMETRIC: u8 = 2;
pub const HOLE_FILLING: u8 = 3;

/// Options of the finishing stages.
#[derive(Debug, Clone, PartialEq)]
pub struct CompleteOptions {
    /// Offer geometric proposals.
    pub proposals: bool,
    /// Most proposal rounds (each seeds at the vertices left open by the previous one).
    pub rounds: usize,
    pub proposal: ProposalOptions,
    /// Close long loops that are cracks (see [`super::cracks`]).
    pub close_cracks: bool,
    /// Most rounds of crack cutting.
    pub crack_rounds: usize,
    /// Most rounds of removing the faces around cracks whose sides overlap and meshing the
    /// region again (kept only when the boundary shrinks).
    pub erode_rounds: usize,
    /// Most rounds of reopening the short loops hole filling left open (see
    /// [`super::reopen`]; kept only when the boundary shrinks). 0 disables.
    pub reopen_rounds: usize,
    pub crack: CrackOptions,
    /// Close the long loops of parts that are closed but for holes the scanner never sampled
    /// (see [`super::shadows`]), after every other stage.
    pub close_shadows: bool,
    pub shadow: ShadowOptions,
}

impl Default for CompleteOptions {
    fn default() -> Self {
        Self {
            proposals: true,
            rounds: 3,
            proposal: ProposalOptions::default(),
            close_cracks: true,
            crack_rounds: 3,
            erode_rounds: 4,
            reopen_rounds: 2,
            crack: CrackOptions::default(),
            close_shadows: true,
            shadow: ShadowOptions::default(),
        }
    }
}

/// Counters of the finishing stages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CompleteStats {
    /// Second-chance triangles offered (all vertices open) and accepted.
    pub second_offered: usize,
    pub second_faces: usize,
    /// Geometric proposals offered and accepted over all rounds (crack cuts included).
    pub geometric_offered: usize,
    pub geometric_faces: usize,
    pub rounds: usize,
    /// Long loops (> max_hole edges) measured, and how many were cracks.
    pub long_loops: usize,
    pub crack_loops: usize,
    /// Faces of proposals across cracks (part of `geometric_faces`).
    pub crack_cut_faces: usize,
    /// Why offered triangles were refused (second chance and geometric, summed).
    pub refused_edge: usize,
    pub refused_vertex: usize,
    pub refused_fold: usize,
    pub refused_orientation: usize,
    /// Faces removed around overlapping cracks before meshing them again.
    pub eroded_faces: usize,
    /// Pinch-repair faces of these passes (part of `second_faces` / `geometric_faces`).
    pub pinch_faces: usize,
    /// Short loops left open by hole filling that were reopened, and the faces removed around
    /// them (see [`super::reopen`]; counted only where the round was kept).
    pub reopened_loops: usize,
    pub reopened_faces: usize,
}

impl CompleteStats {
    /// Adds the counters of `o` (tiles: one per tile).
    pub fn add(&mut self, o: &CompleteStats) {
        self.second_offered += o.second_offered;
        self.second_faces += o.second_faces;
        self.geometric_offered += o.geometric_offered;
        self.geometric_faces += o.geometric_faces;
        self.rounds += o.rounds;
        self.long_loops += o.long_loops;
        self.crack_loops += o.crack_loops;
        self.crack_cut_faces += o.crack_cut_faces;
        self.refused_edge += o.refused_edge;
        self.refused_vertex += o.refused_vertex;
        self.refused_fold += o.refused_fold;
        self.refused_orientation += o.refused_orientation;
        self.eroded_faces += o.eroded_faces;
        self.pinch_faces += o.pinch_faces;
        self.reopened_loops += o.reopened_loops;
        self.reopened_faces += o.reopened_faces;
    }

    fn count(&mut self, m: &ManifoldStats) {
        self.refused_edge += m.refused_edge;
        self.refused_vertex += m.refused_vertex;
        self.refused_fold += m.refused_fold;
        self.refused_orientation += m.refused_orientation;
        self.pinch_faces += m.pinch_faces;
    }
}

/// Second-chance stage: `second` (triangles below the threshold) offered where the mesh is
/// open. Returns faces added. `edges` indexes `faces` or a prefix of them (faces are only
/// appended between the stages; each stage indexes the rest first), so that the stages share
/// one index instead of building one each.
#[allow(clippy::too_many_arguments)]
pub(crate) fn second_chance(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    mut second: TriangleSoup,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    scope: Scope,
) {
    edges.append(faces);
    let open = edges.open_vertices(faces);
    retain_open(&mut second, &open);
    scope.retain_accepted(&mut second);
    stats.second_offered = second.len();
    let before = faces.len();
    let m = scope.extend(vertices, faces, edges, &second, mopts);
    stats.count(&m);
    stats.second_faces = faces.len() - before;
}

/// One proposal round at `seeds` (open, indexed vertices); returns faces added.
#[allow(clippy::too_many_arguments)]
pub(super) fn proposal_round(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    index: &PointIndex,
    open: &[bool],
    seeds: &[u32],
    popts: &ProposalOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    rims: Option<&Boundary>,
    scope: Scope,
) -> usize {
    let seeds: Vec<u32> = match scope.seedable {
        Some(ok) => seeds
            .iter()
            .copied()
            .filter(|&v| ok.get(v as usize) == Some(&true))
            .collect(),
        None => seeds.to_vec(),
    };
    let mut soup = propose(vertices, index, open, &seeds, popts);
    scope.retain_accepted(&mut soup);
    if let Some(b) = rims {
        soup.triangles.retain(|t| {
            !b.on_rim(t.key, RIM_SPAN) || max_angle_cos(vertices, t.key) > RIM_MAX_ANGLE_COS
        });
    }
    stats.geometric_offered += soup.len();
    let before = faces.len();
    let m = scope.extend(vertices, faces, edges, &soup, mopts);
    stats.count(&m);
    let added = faces.len() - before;
    stats.geometric_faces += added;
    added
}

/// Loop steps within which a proposal on one long loop is a bite of its rim.
const RIM_SPAN: usize = 8;
/// cos(100 degrees): a triangle on the rim with a wider angle shaves the rim; one without
/// fills a dent (a face the detector missed at the border).
const RIM_MAX_ANGLE_COS: f64 = -0.173_648_177_666_930_3;

/// Cosine of the largest angle of a triangle.
fn max_angle_cos(vertices: &[[f64; 3]], t: [u32; 3]) -> f64 {
    let p = t.map(|v| point(vertices, v));
    (0..3)
        .map(|i| {
            let (a, b, c) = (p[i], p[(i + 1) % 3], p[(i + 2) % 3]);
            let (u, w) = (b - a, c - a);
            u.dot(w) / (u.dot(u) * w.dot(w)).sqrt()
        })
        .fold(1.0, f64::min)
}

/// Geometric stage: proposal rounds around every open vertex. Proposals that only shave the
/// rim of a loop longer than `max_hole` (all three vertices within a few steps along it, an
/// angle over 100 degrees) are left out: that is where openings would be eaten one sliver at
/// a time; cracks are closed by the crack stage instead. `edges`: as in [`second_chance`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn geometric(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    index: &PointIndex,
    max_hole: usize,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    scope: Scope,
) {
    edges.append(faces);
    for _ in 0..opts.rounds {
        let open = edges.open_vertices(faces);
        let seeds: Vec<u32> = (0..vertices.len() as u32)
            .filter(|&v| open[v as usize] && index.contains(v))
            .collect();
        if seeds.is_empty() {
            break;
        }
        stats.rounds += 1;
        let loops = loops_from_boundary_edges(vertices.len(), edges.boundary_edges());
        let rims = Boundary::new(vertices, loops, max_hole);
        let added = proposal_round(
            vertices,
            faces,
            edges,
            index,
            &open,
            &seeds,
            &opts.proposal,
            mopts,
            stats,
            Some(&rims),
            scope,
        );
        if added == 0 {
            break;
        }
    }
}

/// Crack stage, first half: the cracks zipped, then proposals across them (wider radius: up
/// to the crack width) seeded at their vertices and the open points around them; in up to
/// `crack_rounds` rounds (what one round leaves is measured again). `stats.long_loops` and
/// `stats.crack_loops` describe the loops before the first round. `edges`: as in
/// [`second_chance`]; it indexes the faces left at the end (erosion removes some).
#[allow(clippy::too_many_arguments)]
pub(crate) fn cut_cracks(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    tags: &mut Vec<u8>,
    index: &PointIndex,
    max_hole: usize,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    scope: Scope,
) {
    edges.append(faces);
    for round in 0..opts.crack_rounds {
        let before = faces.len();
        let cracks = cut_cracks_once(
            vertices, faces, edges, index, max_hole, opts, mopts, stats, scope,
        );
        if round == 0 {
            (stats.long_loops, stats.crack_loops) = cracks;
        }
        if faces.len() == before {
            break;
        }
    }
    tags.resize(faces.len(), GEOMETRIC);
    // with orientation groups, erosion needs to know which faces stay (`keep`)
    let mut marks = match (scope.groups, scope.keep) {
        (Some(g), Some(k)) => Some(Marks {
            groups: g.to_vec(),
            keep: k.to_vec(),
        }),
        _ => None,
    };
    for _ in 0..opts.erode_rounds {
        if !erode_cracks(
            vertices,
            faces,
            edges,
            tags,
            index,
            max_hole,
            opts,
            mopts,
            stats,
            scope,
            marks.as_mut(),
        ) {
            break;
        }
    }
}

/// Where the two sides of a crack overlap (folds: nothing can be added between them), the
/// faces around the crack are removed and the region is triangulated again from scratch by
/// proposals and the zipper. Kept only when the crack's boundary shrinks; returns whether it
/// was kept. Faces removed come off the face list (and `tags`, the source of each face, in
/// step; new faces are tagged [`GEOMETRIC`]). With orientation groups (a tile) it runs only
/// when `scope.keep` says which faces must stay; groups and keep marks follow the removals.
#[allow(clippy::too_many_arguments)]
fn erode_cracks(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    tags: &mut Vec<u8>,
    index: &PointIndex,
    max_hole: usize,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    scope: Scope,
    marks: Option<&mut Marks>,
) -> bool {
    let nv = vertices.len();
    if scope.groups.is_some() != marks.is_some() {
        return false;
    }
    let once = loops_from_boundary_edges(nv, edges.boundary_edges());
    let (boundary, _, loops) = long_loops(
        vertices,
        faces,
        once,
        index,
        max_hole,
        &opts.crack,
        scope.measured,
    );
    let mut on_crack = vec![false; nv];
    let mut any = false;
    for (l, _) in loops.iter().filter(|(_, g)| g.crack) {
        for &v in &boundary.loops[*l] {
            on_crack[v as usize] = true;
            any = true;
        }
    }
    if !any {
        return false;
    }
    let mut marks = marks;
    let saved = Snapshot::take(faces, tags, stats, edges, marks.as_deref());
    let b0 = edges.boundary_edge_count();
    let removed = remesh_around(
        vertices,
        faces,
        edges,
        tags,
        index,
        &on_crack,
        opts,
        mopts,
        stats,
        scope,
        marks.as_deref_mut(),
    );
    let scope = Scope {
        groups: marks.as_deref().map(|m| m.groups.as_slice()),
        keep: marks.as_deref().map(|m| m.keep.as_slice()),
        ..scope
    };
    cut_cracks_once(
        vertices, faces, edges, index, max_hole, opts, mopts, stats, scope,
    );
    tags.resize(faces.len(), GEOMETRIC);
    if edges.boundary_edge_count() < b0 {
        stats.eroded_faces += removed;
        true
    } else {
        saved.restore(faces, tags, stats, edges, marks);
        false
    }
}

/// One round of [`cut_cracks`]; returns (long loops, cracks) measured before it.
#[allow(clippy::too_many_arguments)]
fn cut_cracks_once(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    index: &PointIndex,
    max_hole: usize,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    scope: Scope,
) -> (usize, usize) {
    let once = loops_from_boundary_edges(vertices.len(), edges.boundary_edges());
    let (boundary, used, loops) = long_loops(
        vertices,
        faces,
        once,
        index,
        max_hole,
        &opts.crack,
        scope.measured,
    );
    let counts = (loops.len(), loops.iter().filter(|(_, g)| g.crack).count());
    if counts.1 == 0 {
        return counts;
    }
    let open = edges.open_vertices(faces);
    let mut seeds: Vec<u32> = Vec::new();
    let mut nb = Vec::new();
    for (l, _) in loops.iter().filter(|(_, g)| g.crack) {
        for &v in &boundary.loops[*l] {
            seeds.push(v);
            index.nearest_to_vertex(vertices, v, opts.proposal.k + 1, &mut nb);
            seeds.extend(nb.iter().map(|x| x.1).filter(|&w| open[w as usize]));
        }
    }
    seeds.sort_unstable();
    seeds.dedup();
    seeds.retain(|&v| index.contains(v));
    let popts = ProposalOptions {
        max_radius: opts.proposal.max_radius.max(opts.crack.max_width / 2.0),
        ..opts.proposal.clone()
    };
    let before = stats.geometric_faces;
    // zip along each crack first, then what proposals across it still find
    let mut zip = Vec::new();
    for (l, _) in loops.iter().filter(|(_, g)| g.crack) {
        zipper_candidates(vertices, index, &used, &boundary, *l, &opts.crack, &mut zip);
    }
    let mut zip = TriangleSoup::from_candidates(&zip);
    scope.retain_accepted(&mut zip);
    stats.geometric_offered += zip.len();
    let n0 = faces.len();
    let m = scope.extend(vertices, faces, edges, &zip, mopts);
    stats.count(&m);
    stats.geometric_faces += faces.len() - n0;
    let open = edges.open_vertices(faces);
    seeds.retain(|&v| open[v as usize]);
    proposal_round(
        vertices, faces, edges, index, &open, &seeds, &popts, mopts, stats, None, scope,
    );
    stats.crack_cut_faces += stats.geometric_faces - before;
    counts
}

/// Keeps the faces (and their per-face tags) whose `alive` entry is set.
pub(crate) fn retain_alive<T, U>(faces: &mut Vec<T>, tags: &mut Vec<U>, alive: &[bool]) {
    retain_by(faces, alive);
    retain_by(tags, alive);
}

/// Keeps the entries whose `alive` entry is set.
fn retain_by<T>(v: &mut Vec<T>, alive: &[bool]) {
    let mut keep = alive.iter();
    v.retain(|_| *keep.next().unwrap_or(&false));
}

#[cfg(test)]
mod tests {
    use super::super::proposals::tests::sheet;
    use super::*;

    /// Seeding only where `accept` can take faces changes nothing: the same faces, in the same
    /// order, as seeding at every open vertex (a proposal holds its seed, so one seeded outside
    /// `seedable` is always refused).
    #[test]
    fn seedable_vertices_give_the_faces_of_every_seed() {
        let v = sheet();
        let core: Vec<bool> = v.iter().map(|p| p[0] < 14.0).collect();
        let accept = |t: [u32; 3]| t.iter().all(|&l| core[l as usize]);
        let run = |seedable: Option<&[bool]>| {
            let mut faces = Vec::new();
            let mut st = CompleteStats::default();
            let scope = Scope {
                accept: Some(&accept),
                seedable,
                ..Scope::default()
            };
            let (opts, mopts) = (CompleteOptions::default(), ManifoldOptions::default());
            let index = PointIndex::new(&v);
            let mut edges = FaceEdges::new(v.len(), &faces);
            let e = &mut edges;
            geometric(&v, &mut faces, e, &index, 12, &opts, &mopts, &mut st, scope);
            (faces, st.geometric_offered)
        };
        let (all, offered_all) = run(None);
        let (some, offered_some) = run(Some(&core));
        assert!(all.len() > 400, "{} faces", all.len());
        assert!(all.iter().flatten().all(|&l| core[l as usize]));
        assert_eq!(all, some);
        assert_eq!(offered_all, offered_some);
    }
}
