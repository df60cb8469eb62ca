//! The assembly pipeline: soup → manifold selection → hole filling → orientation.

use super::checks::{check_faces, MeshReport};
use super::holes::{fill_holes, HoleOptions, HoleStats};
use super::manifold::{enforce_manifold, select_manifold, ManifoldOptions, ManifoldStats};
use super::orient::{orient_faces, OrientStats};
use super::soup::TriangleSoup;
use super::{Candidate, Mesh};
use std::time::Instant;

/// Options of [`assemble`].
#[derive(Debug, Clone, PartialEq)]
pub struct AssembleOptions {
    /// Longest boundary loop (edges) closed by hole filling; 0 disables it.
    pub max_hole: usize,
    /// Minimum opening angle (degrees) between two faces sharing an edge; smaller ones are
    /// folds ("flaps") and are refused, both in selection and in hole filling. 0 disables.
    pub min_dihedral_deg: f64,
    /// Candidates with radius ratio below this are dropped (degenerate ones always are).
    pub min_quality: f64,
    /// Join the fans of pinched vertices with small triangles (see `manifold`).
    pub repair_pinches: bool,
    /// Turn closed components so that their normals point outwards.
    pub orient_outward: bool,
}

impl Default for AssembleOptions {
    fn default() -> Self {
        Self {
            max_hole: 20,
            min_dihedral_deg: 20.0,
            min_quality: 0.0,
            repair_pinches: true,
            orient_outward: true,
        }
    }
}

/// Seconds spent per stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageSeconds {
    pub soup: f64,
    pub select: f64,
    pub holes: f64,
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
    /// Faces removed by the final safety net (expected 0).
    pub safety_removed: usize,
    pub orient: OrientStats,
    pub report: MeshReport,
    pub seconds: StageSeconds,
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
    let soup = TriangleSoup::from_candidates(candidates);
    stats.dropped_candidates = soup.dropped;
    stats.soup_triangles = soup.len();
    let t1 = Instant::now();
    let mopts = ManifoldOptions {
        min_dihedral_deg: opts.min_dihedral_deg,
        min_quality: opts.min_quality,
        repair_pinches: opts.repair_pinches,
        ..Default::default()
    };
    let (mut faces, mstats) = select_manifold(vertices, &soup, &mopts);
    drop(soup);
    stats.manifold = mstats;
    let t2 = Instant::now();
    let hopts = HoleOptions {
        max_hole: opts.max_hole,
        min_dihedral_deg: opts.min_dihedral_deg,
        ..Default::default()
    };
    stats.holes = fill_holes(vertices, &mut faces, &hopts);
    let t3 = Instant::now();
    stats.orient = orient_faces(vertices, &mut faces, opts.orient_outward);
    let t4 = Instant::now();
    // Safety net: the stages above are manifold by construction; verify, and repair anyway.
    let mut report = check_faces(vertices.len(), &faces);
    if !report.is_manifold() || report.degenerate_faces > 0 || report.duplicate_faces > 0 {
        let rank: Vec<u32> = (0..faces.len() as u32).collect();
        let mut alive = vec![true; faces.len()];
        stats.safety_removed = enforce_manifold(vertices.len(), &faces, &rank, &mut alive);
        let mut k = 0;
        faces.retain(|_| {
            k += 1;
            alive[k - 1]
        });
        // remove exact duplicates (they are manifold-legal but meaningless)
        let mut seen = std::collections::HashSet::with_capacity(faces.len());
        faces.retain(|t| {
            let mut s = *t;
            s.sort_unstable();
            seen.insert(s)
        });
        stats.orient = orient_faces(vertices, &mut faces, opts.orient_outward);
        report = check_faces(vertices.len(), &faces);
    }
    stats.report = report;
    let t5 = Instant::now();
    stats.seconds = StageSeconds {
        soup: (t1 - t0).as_secs_f64(),
        select: (t2 - t1).as_secs_f64(),
        holes: (t3 - t2).as_secs_f64(),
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
