//! Meshing a region again: the faces around some vertices are removed and the region is
//! proposed anew (crack erosion in [`super::complete`], reopening in [`super::reopen`]).

use super::complete::GEOMETRIC;
use super::complete::{proposal_round, retain_alive, CompleteOptions, CompleteStats, Scope};
use super::edges::FaceEdges;
use super::manifold::{enforce_manifold_keep, Crowding, ManifoldOptions};
use super::proposals::PointIndex;

/// Marks on the faces given to the completion (see [`Scope::groups`] and [`Scope::keep`]),
/// carried through the stages that remove faces (crack erosion, `reopen`) as faces come and go.
#[derive(Debug, Clone, Default)]
pub struct Marks {
    pub groups: Vec<u32>,
    pub keep: Vec<bool>,
}

/// What a trial re-meshing (crack erosion, reopening) undoes when the boundary did not
/// shrink: the faces, their tags, the counters and the marks. The edge index is rebuilt from
/// the faces on restore rather than copied: a copy of a seam batch's is ~40 bytes per face,
/// held through every trial, and most trials are kept.
pub(crate) struct Snapshot {
    faces: Vec<[u32; 3]>,
    tags: Vec<u8>,
    stats: CompleteStats,
    marks: Option<Marks>,
}

impl Snapshot {
    pub(crate) fn take(
        faces: &[[u32; 3]],
        tags: &[u8],
        stats: &CompleteStats,
        edges: &FaceEdges,
        marks: Option<&Marks>,
    ) -> Snapshot {
        // restore rebuilds the index from all of `faces`
        debug_assert_eq!(edges.len(), faces.len(), "the edge index lags the faces");
        Snapshot {
            faces: faces.to_vec(),
            tags: tags.to_vec(),
            stats: stats.clone(),
            marks: marks.cloned(),
        }
    }

    pub(crate) fn restore(
        self,
        faces: &mut Vec<[u32; 3]>,
        tags: &mut Vec<u8>,
        stats: &mut CompleteStats,
        edges: &mut FaceEdges,
        marks: Option<&mut Marks>,
    ) {
        // into the lists' own allocations, which keep their room to grow
        faces.clear();
        faces.extend_from_slice(&self.faces);
        tags.clear();
        tags.extend_from_slice(&self.tags);
        *stats = self.stats;
        edges.rebuild(faces);
        if let (Some(m), Some(s)) = (marks, self.marks) {
            *m = s;
        }
    }
}

/// Removes the faces touching the vertices `on` marks (never those `marks` keeps; a vertex
/// the removal pinches keeps its largest fan) and meshes the region again with up to
/// `opts.rounds` rounds of proposals seeded there and at the open points around; `faces`,
/// `edges`, `tags` (new faces: [`GEOMETRIC`]) and `marks` follow. Returns the faces removed.
#[allow(clippy::too_many_arguments)]
pub(crate) fn remesh_around(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    tags: &mut Vec<u8>,
    index: &PointIndex,
    on: &[bool],
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    stats: &mut CompleteStats,
    scope: Scope,
    mut marks: Option<&mut Marks>,
) -> usize {
    let nv = vertices.len();
    let n_before = faces.len();
    // the face marks live only as long as the removal: the proposal rounds below hold the
    // largest allocations of a seam batch
    let alive = {
        let kept: Vec<bool> = (0..n_before)
            .map(|f| {
                marks
                    .as_deref()
                    .and_then(|m| m.keep.get(f))
                    .copied()
                    .unwrap_or(false)
            })
            .collect();
        let mut alive: Vec<bool> = faces
            .iter()
            .zip(&kept)
            .map(|(t, &k)| k || !t.iter().any(|&v| on[v as usize]))
            .collect();
        // removing faces can pinch a vertex: keep its largest fan (and the faces that must
        // stay); the repair reads only the faces still alive
        let rank: Vec<u32> = (0..n_before as u32).collect();
        // removing faces adds no face to an edge: the edge sort is needed only if one was
        // crowded
        let crowding = if edges.len() == n_before && !edges.has_crowded_edge() {
            Crowding::Absent
        } else {
            Crowding::Possible
        };
        enforce_manifold_keep(nv, faces, &rank, &mut alive, &kept, crowding);
        alive
    };
    if let Some(m) = marks.as_deref_mut() {
        m.groups.resize(n_before, u32::MAX);
        m.keep.resize(n_before, false);
        retain_alive(&mut m.groups, &mut m.keep, &alive);
    }
    retain_alive(faces, tags, &alive);
    edges.rebuild(faces);
    let scope = Scope {
        groups: scope
            .groups
            .and(marks.as_deref().map(|m| m.groups.as_slice())),
        keep: scope.keep.and(marks.as_deref().map(|m| m.keep.as_slice())),
        ..scope
    };
    let mut seeds: Vec<u32> = Vec::new();
    let mut nb = Vec::new();
    let open = edges.open_vertices(faces);
    for v in 0..nv as u32 {
        if on[v as usize] {
            seeds.push(v);
            index.nearest_to_vertex(vertices, v, opts.proposal.k + 1, &mut nb);
            seeds.extend(nb.iter().map(|x| x.1).filter(|&w| open[w as usize]));
        }
    }
    seeds.sort_unstable();
    seeds.dedup();
    seeds.retain(|&v| index.contains(v) && open[v as usize]);
    for _ in 0..opts.rounds {
        let open = edges.open_vertices(faces);
        seeds.retain(|&v| open[v as usize]);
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
            None,
            scope,
        );
        if added == 0 {
            break;
        }
    }
    tags.resize(faces.len(), GEOMETRIC);
    n_before - alive.iter().filter(|&&a| a).count()
}
