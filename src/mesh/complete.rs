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

use super::cracks::{classify_loop, zipper_candidates, Boundary, CrackOptions, LoopGeometry};
use super::extend::{extend_manifold, open_vertices, retain_open};
use super::holes::boundary_loops;
use super::manifold::{ManifoldOptions, ManifoldStats};
use super::proposals::{propose, PointIndex, ProposalOptions};
use super::soup::TriangleSoup;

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
    pub crack: CrackOptions,
}

impl Default for CompleteOptions {
    fn default() -> Self {
        Self {
            proposals: true,
            rounds: 3,
            proposal: ProposalOptions::default(),
            close_cracks: true,
            crack: CrackOptions::default(),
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
    /// Pinch-repair faces of these passes (part of `second_faces` / `geometric_faces`).
    pub pinch_faces: usize,
}

impl CompleteStats {
    fn count(&mut self, m: &ManifoldStats) {
        self.refused_edge += m.refused_edge;
        self.refused_vertex += m.refused_vertex;
        self.refused_fold += m.refused_fold;
        self.refused_orientation += m.refused_orientation;
        self.pinch_faces += m.pinch_faces;
    }
}

/// Second-chance stage: `second` (triangles below the threshold) offered where the mesh is
/// open. Returns faces added.
pub fn second_chance(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    mut second: TriangleSoup,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
) {
    let open = open_vertices(vertices.len(), faces);
    retain_open(&mut second, &open);
    stats.second_offered = second.len();
    let before = faces.len();
    let m = extend_manifold(vertices, faces, &second, mopts);
    stats.count(&m);
    stats.second_faces = faces.len() - before;
}

/// One proposal round at `seeds` (open, indexed vertices); returns faces added.
#[allow(clippy::too_many_arguments)]
fn proposal_round(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    index: &PointIndex,
    open: &[bool],
    seeds: &[u32],
    popts: &ProposalOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
) -> usize {
    let soup = propose(vertices, index, open, seeds, popts);
    stats.geometric_offered += soup.len();
    let before = faces.len();
    let m = extend_manifold(vertices, faces, &soup, mopts);
    stats.count(&m);
    let added = faces.len() - before;
    stats.geometric_faces += added;
    added
}

/// Geometric stage: proposal rounds around every open vertex.
pub fn geometric(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    index: &PointIndex,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
) {
    for _ in 0..opts.rounds {
        let open = open_vertices(vertices.len(), faces);
        let seeds: Vec<u32> = (0..vertices.len() as u32)
            .filter(|&v| open[v as usize] && index.contains(v))
            .collect();
        if seeds.is_empty() {
            break;
        }
        stats.rounds += 1;
        let added = proposal_round(
            vertices,
            faces,
            index,
            &open,
            &seeds,
            &opts.proposal,
            mopts,
            stats,
        );
        if added == 0 {
            break;
        }
    }
}

/// The boundary of a mesh, which vertices have a face, and the geometry of each loop longer
/// than `max_hole` (by loop index).
pub fn long_loops(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    index: &PointIndex,
    max_hole: usize,
    copts: &CrackOptions,
) -> (Boundary, Vec<bool>, Vec<(usize, LoopGeometry)>) {
    let nv = vertices.len();
    let mut used = vec![false; nv];
    for t in faces {
        for &v in t {
            if let Some(u) = used.get_mut(v as usize) {
                *u = true;
            }
        }
    }
    let boundary = Boundary::new(vertices, boundary_loops(nv, faces));
    let long = (0..boundary.loops.len())
        .filter(|&l| boundary.loops[l].len() > max_hole)
        .map(|l| {
            (
                l,
                classify_loop(vertices, index, &used, &boundary, l, copts),
            )
        })
        .collect();
    (boundary, used, long)
}

/// Crack stage, first half: proposals across every crack (wider radius: up to the crack
/// width), seeded at its vertices and the open points around them.
pub fn cut_cracks(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    index: &PointIndex,
    max_hole: usize,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
) {
    let (boundary, used, loops) = long_loops(vertices, faces, index, max_hole, &opts.crack);
    stats.long_loops = loops.len();
    stats.crack_loops = loops.iter().filter(|(_, g)| g.crack).count();
    if stats.crack_loops == 0 {
        return;
    }
    let open = open_vertices(vertices.len(), faces);
    let mut seeds: Vec<u32> = Vec::new();
    let mut nb = Vec::new();
    for (l, _) in loops.iter().filter(|(_, g)| g.crack) {
        for &v in &boundary.loops[*l] {
            seeds.push(v);
            index.nearest(vertices, vertices[v as usize], opts.proposal.k + 1, &mut nb);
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
    let zip = TriangleSoup::from_candidates(&zip);
    stats.geometric_offered += zip.len();
    let n0 = faces.len();
    let m = extend_manifold(vertices, faces, &zip, mopts);
    stats.count(&m);
    stats.geometric_faces += faces.len() - n0;
    let open = open_vertices(vertices.len(), faces);
    seeds.retain(|&v| open[v as usize]);
    proposal_round(vertices, faces, index, &open, &seeds, &popts, mopts, stats);
    stats.crack_cut_faces = stats.geometric_faces - before;
}
