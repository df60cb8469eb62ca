//! The assembly pipeline: soup → manifold selection of the confident candidates → second
//! chance → geometric proposals → cracks → hole filling → orientation (see [`super::complete`]).

use super::checks::{check_faces, MeshReport};
use super::complete::{cut_cracks, geometric, second_chance, Scope};
use super::complete::{CompleteOptions, CompleteStats};
use super::complete::{CONFIDENT, GEOMETRIC, HOLE_FILLING, SECOND_CHANCE};
use super::cracks::fill_crack_holes;
use super::holes::{fill_holes, HoleOptions, HoleStats};
use super::manifold::{enforce_manifold, select_manifold, ManifoldOptions, ManifoldStats};
use super::orient::{orient_faces, OrientStats};
use super::proposals::PointIndex;
use super::reopen::{reopen_holes, Part};
use super::shadows::fill_shadows;
use super::soup::TriangleSoup;
use super::{Candidate, Mesh};
use crate::mesh::edges::FaceEdges;
use std::time::Instant;

/// Options of [`assemble`].
#[derive(Debug, Clone, PartialEq)]
pub struct AssembleOptions {
    /// Longest boundary loop (edges) closed by hole filling; 0 disables it.
    pub max_hole: usize,
    /// Minimum opening angle (degrees) between two faces sharing an edge; smaller ones are
    /// folds ("flaps") and are refused, both in selection and in hole filling. 0 disables.
    pub min_dihedral_deg: f64,
    /// Faces opening sharper than this (degrees) against their neighbours are selected only
    /// after the smoother ones, joins among them by vote (see `manifold`). 0 disables.
    pub defer_dihedral_deg: f64,
    /// Candidates with radius ratio below this are dropped (degenerate ones always are).
    pub min_quality: f64,
    /// Join the fans of pinched vertices with small triangles (see `manifold`).
    pub repair_pinches: bool,
    /// Turn closed components so that their normals point outwards.
    pub orient_outward: bool,
    /// Candidates below this confidence are *second chance*: offered only after the confident
    /// ones are selected, where the mesh is still open. `None`: every candidate is confident.
    pub confident_threshold: Option<f32>,
    /// Geometric proposals and crack closing.
    pub complete: CompleteOptions,
}

impl Default for AssembleOptions {
    fn default() -> Self {
        Self {
            max_hole: HoleOptions::DEFAULT_MAX_HOLE,
            min_dihedral_deg: ManifoldOptions::DEFAULT_MIN_DIHEDRAL_DEG,
            defer_dihedral_deg: ManifoldOptions::DEFAULT_DEFER_DIHEDRAL_DEG,
            min_quality: ManifoldOptions::DEFAULT_MIN_QUALITY,
            repair_pinches: true,
            orient_outward: true,
            confident_threshold: None,
            complete: CompleteOptions::default(),
        }
    }
}

impl AssembleOptions {
    /// The selection's options (every stage that selects faces uses these).
    pub fn manifold_options(&self) -> ManifoldOptions {
        ManifoldOptions {
            min_dihedral_deg: self.min_dihedral_deg,
            defer_dihedral_deg: self.defer_dihedral_deg,
            min_quality: self.min_quality,
            repair_pinches: self.repair_pinches,
            ..Default::default()
        }
    }
}

/// Seconds of the finishing stages, one by one (see [`super::complete`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CompletionSeconds {
    pub second_chance: f64,
    /// Geometric proposals (with the point index they query).
    pub proposals: f64,
    /// Crack cuts and erosion.
    pub cracks: f64,
    /// Hole filling and the long crack fill.
    pub fill: f64,
    pub reopen: f64,
    pub shadows: f64,
}

/// Seconds spent per stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageSeconds {
    pub soup: f64,
    pub select: f64,
    /// Second chance, geometric proposals and crack cuts.
    pub complete: f64,
    /// Hole filling, the long crack fill, reopening and shadows.
    pub holes: f64,
    /// `complete` and `holes` step by step.
    pub steps: CompletionSeconds,
    pub orient: f64,
    pub check: f64,
    pub total: f64,
}

/// What [`assemble`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AssembleStats {
    pub candidates: usize,
    /// Candidates dropped for repeated vertices.
    pub dropped_candidates: usize,
    pub soup_triangles: usize,
    pub manifold: ManifoldStats,
    pub holes: HoleStats,
    /// Long loops closed because they are cracks (after `holes`).
    pub crack_holes: HoleStats,
    /// Long loops closed because their parts are closed but for them (after everything else).
    pub shadow_holes: HoleStats,
    pub complete: CompleteStats,
    pub sources: FaceSources,
    /// Faces removed by the final safety net (expected 0).
    pub safety_removed: usize,
    pub orient: OrientStats,
    pub report: MeshReport,
    pub seconds: StageSeconds,
}

/// How many output faces came from each source.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FaceSources {
    /// Selected from the candidates at or above the threshold (pinch repairs included).
    pub confident: usize,
    /// Candidates below the threshold, accepted where the mesh was open.
    pub second_chance: usize,
    /// Geometric proposals (crack cuts included).
    pub geometric: usize,
    /// Hole filling (small loops and cracks).
    pub hole_filling: usize,
}

impl FaceSources {
    /// Counts one face of source `tag` ([`CONFIDENT`], [`SECOND_CHANCE`], [`GEOMETRIC`], any
    /// other: hole filling).
    pub fn count(&mut self, tag: u8) {
        let n = match tag {
            CONFIDENT => &mut self.confident,
            SECOND_CHANCE => &mut self.second_chance,
            GEOMETRIC => &mut self.geometric,
            _ => &mut self.hole_filling,
        };
        *n += 1;
    }

    /// Takes back one face of source `tag` (a face removed after it was counted).
    pub fn uncount(&mut self, tag: u8) {
        let n = match tag {
            CONFIDENT => &mut self.confident,
            SECOND_CHANCE => &mut self.second_chance,
            GEOMETRIC => &mut self.geometric,
            _ => &mut self.hole_filling,
        };
        *n = n.saturating_sub(1);
    }

    /// Adds the counts of `o`.
    pub fn add(&mut self, o: &FaceSources) {
        self.confident += o.confident;
        self.second_chance += o.second_chance;
        self.geometric += o.geometric;
        self.hole_filling += o.hole_filling;
    }
}

impl std::fmt::Display for FaceSources {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "confident {}, second chance {}, geometric {}, hole filling {}",
            self.confident, self.second_chance, self.geometric, self.hole_filling
        )
    }
}

/// Candidates split by `threshold` into the confident soup and the second-chance soup (the
/// triangles predicted only below it).
pub fn split_soups(
    candidates: &[Candidate],
    threshold: Option<f32>,
) -> (TriangleSoup, Option<TriangleSoup>) {
    let Some(t) = threshold else {
        return (TriangleSoup::from_candidates(candidates), None);
    };
    let (hi, lo): (Vec<Candidate>, Vec<Candidate>) =
        candidates.iter().partition(|c| c.confidence >= t);
    let conf = TriangleSoup::from_candidates(&hi);
    let mut low = TriangleSoup::from_candidates(&lo);
    low.dropped = 0;
    // both sorted by key: drop from `low` what the confident soup holds
    let mut j = 0;
    low.triangles.retain(|t| {
        while j < conf.triangles.len() && conf.triangles[j].key < t.key {
            j += 1;
        }
        !(j < conf.triangles.len() && conf.triangles[j].key == t.key)
    });
    (conf, Some(low))
}

fn distinct(t: [u32; 3]) -> bool {
    t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
}

/// Builds an edge- and vertex-manifold mesh whose vertices are `vertices` (in order) from
/// candidate triangles. The result never has a non-manifold edge or vertex.
pub fn assemble(
    vertices: &[[f64; 3]],
    candidates: &[Candidate],
    opts: &AssembleOptions,
) -> (Mesh, AssembleStats) {
    let t0 = Instant::now();
    let mut stats = AssembleStats {
        candidates: candidates.len(),
        ..Default::default()
    };
    let (soup, low) = split_soups(candidates, opts.confident_threshold);
    stats.dropped_candidates =
        candidates.len() - candidates.iter().filter(|c| distinct(c.tri)).count();
    stats.soup_triangles = soup.len() + low.as_ref().map_or(0, |l| l.len());
    let t1 = Instant::now();
    let mopts = opts.manifold_options();
    let (mut faces, mstats) = select_manifold(vertices, &soup, &mopts);
    drop(soup);
    stats.manifold = mstats;
    let mut tags = vec![CONFIDENT; faces.len()];
    let t2 = Instant::now();
    let c = &opts.complete;
    // one edge index for the completion stages (each appends the faces added before it)
    let mut edges = FaceEdges::new(vertices.len(), &faces);
    if let Some(low) = low {
        second_chance(
            vertices,
            &mut faces,
            &mut edges,
            low,
            &mopts,
            &mut stats.complete,
            Scope::default(),
        );
        tags.resize(faces.len(), SECOND_CHANCE);
    }
    let t_second = Instant::now();
    let index = (c.proposals || c.close_cracks).then(|| PointIndex::new(vertices));
    if let (true, Some(index)) = (c.proposals, &index) {
        geometric(
            vertices,
            &mut faces,
            &mut edges,
            index,
            opts.max_hole,
            c,
            &mopts,
            &mut stats.complete,
            Scope::default(),
        );
        tags.resize(faces.len(), GEOMETRIC);
    }
    let t_proposals = Instant::now();
    if let (true, Some(index)) = (c.close_cracks, &index) {
        cut_cracks(
            vertices,
            &mut faces,
            &mut edges,
            &mut tags,
            index,
            opts.max_hole,
            c,
            &mopts,
            &mut stats.complete,
            Scope::default(),
        );
    }
    let t2b = Instant::now();
    let hopts = HoleOptions {
        max_hole: opts.max_hole,
        min_dihedral_deg: opts.min_dihedral_deg,
        ..Default::default()
    };
    stats.holes = fill_holes(vertices, &mut faces, &hopts);
    if let (true, Some(index)) = (c.close_cracks, &index) {
        let (crack, all) = (&c.crack, |_: &[u32]| true);
        stats.crack_holes = fill_crack_holes(vertices, &mut faces, index, &hopts, crack, None, all);
    }
    tags.resize(faces.len(), HOLE_FILLING);
    let t_fill = Instant::now();
    if let (true, Some(index)) = (c.proposals && hopts.max_hole >= 3, &index) {
        let (st, holes) = (&mut stats.complete, &mut stats.holes);
        let part = Part::default();
        reopen_holes(
            vertices, &mut faces, &mut tags, index, c, &mopts, &hopts, st, holes, part, None,
        );
    }
    let t_reopen = Instant::now();
    if c.close_shadows {
        let (h, d) = (opts.max_hole, opts.min_dihedral_deg);
        stats.shadow_holes = fill_shadows(vertices, &mut faces, h, d, &c.shadow, |_| true);
        tags.resize(faces.len(), HOLE_FILLING);
    }
    let t3 = Instant::now();
    stats.orient = orient_faces(vertices, &mut faces, opts.orient_outward);
    let t4 = Instant::now();
    // Safety net: the stages above are manifold by construction; verify, and repair anyway.
    let mut report = check_faces(vertices.len(), &faces);
    if !report.is_manifold() || report.degenerate_faces > 0 || report.duplicate_faces > 0 {
        let rank: Vec<u32> = (0..faces.len() as u32).collect();
        let mut alive = vec![true; faces.len()];
        stats.safety_removed = enforce_manifold(vertices.len(), &faces, &rank, &mut alive);
        // remove exact duplicates too (they are manifold-legal but meaningless)
        let mut seen = std::collections::HashSet::with_capacity(faces.len());
        for (f, t) in faces.iter().enumerate() {
            let mut s = *t;
            s.sort_unstable();
            alive[f] &= seen.insert(s);
        }
        super::complete::retain_alive(&mut faces, &mut tags, &alive);
        stats.orient = orient_faces(vertices, &mut faces, opts.orient_outward);
        report = check_faces(vertices.len(), &faces);
    }
    stats.report = report;
    for &t in &tags {
        stats.sources.count(t);
    }
    let t5 = Instant::now();
    stats.seconds = StageSeconds {
        soup: (t1 - t0).as_secs_f64(),
        select: (t2 - t1).as_secs_f64(),
        complete: (t2b - t2).as_secs_f64(),
        holes: (t3 - t2b).as_secs_f64(),
        steps: CompletionSeconds {
            second_chance: (t_second - t2).as_secs_f64(),
            proposals: (t_proposals - t_second).as_secs_f64(),
            cracks: (t2b - t_proposals).as_secs_f64(),
            fill: (t_fill - t2b).as_secs_f64(),
            reopen: (t_reopen - t_fill).as_secs_f64(),
            shadows: (t3 - t_reopen).as_secs_f64(),
        },
        orient: (t4 - t3).as_secs_f64(),
        check: (t5 - t4).as_secs_f64(),
        total: (t5 - t0).as_secs_f64(),
    };
    (
        Mesh {
            vertices: vertices.to_vec(),
            faces,
        },
        stats,
    )
}
