//! Holes that hole filling could not close, reopened: the faces around them are removed, the
//! region is meshed again from its points, and hole filling runs again.
//!
//! On noisy and white-noise clouds most of what stays open after hole filling is loops of 3–6
//! edges whose fill would fold onto a neighbour: the faces around such a hole overlap it (on
//! white-noise fandisk, 16 loops of 3 edges whose one possible face opens at 0–20° against
//! every neighbour). No triangulation of the loop alone closes them; removing the faces that
//! touch the loop and meshing the region again (geometric proposals, then hole filling) can.
//! The result is kept only when the mesh ends with fewer boundary edges.
//!
//! Within a part of the mesh (the tiles' seam pass), [`Part`] says which vertices measure a
//! loop (`scope.measured`), which triangles may be added and which faces must stay, and which
//! loops may be reopened at all (`allow`: the seam pass reopens only loops whose faces around
//! belong to one fragment, since re-meshing across fragments of opposite windings tied them
//! against their final flips: 1–16 inconsistent edges on the building scan); the orientation
//! groups and keep marks of the first faces follow the removals ([`Marks`]).

use super::complete::HOLE_FILLING;
use super::complete::{CompleteOptions, CompleteStats, Scope};
use super::edges::FaceEdges;
use super::holes::{fill_holes_where, loops_from_boundary_edges, HoleOptions, HoleStats};
use super::manifold::ManifoldOptions;
use super::proposals::PointIndex;
use super::remesh::{remesh_around, Marks, Snapshot};

/// Where [`reopen_holes`] works: the scope, and which short loops it may reopen and fill
/// (`None`: every one whose vertices `scope.measured` allows).
#[derive(Clone, Copy, Default)]
pub struct Part<'a> {
    pub scope: Scope<'a>,
    pub allow: Option<&'a LoopFilter<'a>>,
}

/// Which loops (by their vertices) a stage may work on.
pub type LoopFilter<'a> = dyn Fn(&[u32]) -> bool + 'a;

/// Reopens the boundary loops of at most `hopts.max_hole` edges still open (see the module
/// documentation), in up to `opts.reopen_rounds` rounds; each round is kept only when it
/// leaves fewer boundary edges, and its hole filling is added to `holes`. Faces come and go
/// in `faces` and `tags` (and `marks`, which must be given when the scope has groups or keep
/// marks) in step.
#[allow(clippy::too_many_arguments)]
pub fn reopen_holes(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    tags: &mut Vec<u8>,
    index: &PointIndex,
    opts: &CompleteOptions,
    mopts: &ManifoldOptions,
    hopts: &HoleOptions,
    stats: &mut CompleteStats,
    holes: &mut HoleStats,
    part: Part,
    mut marks: Option<&mut Marks>,
) {
    let scope = part.scope;
    if (scope.groups.is_some() || scope.keep.is_some()) && marks.is_none() {
        return;
    }
    let round = Round {
        vertices,
        index,
        opts,
        mopts,
        hopts,
        part,
    };
    // one edge index for all rounds: each round keeps it in step with `faces`
    let mut edges = FaceEdges::new(vertices.len(), faces);
    for _ in 0..opts.reopen_rounds {
        let m = marks.as_deref_mut();
        let once = round.run(faces, &mut edges, tags, stats, m);
        let Some(h) = once else {
            break;
        };
        holes.loops += h.loops;
        holes.filled += h.filled;
        holes.partially_filled += h.partially_filled;
        holes.too_large += h.too_large;
        holes.unfillable += h.unfillable;
        holes.faces_added += h.faces_added;
    }
}

/// What every round of [`reopen_holes`] works with.
struct Round<'a> {
    vertices: &'a [[f64; 3]],
    index: &'a PointIndex,
    opts: &'a CompleteOptions,
    mopts: &'a ManifoldOptions,
    hopts: &'a HoleOptions,
    part: Part<'a>,
}

impl Round<'_> {
    /// One round; `None` when nothing was reopened or the round was undone.
    fn run(
        &self,
        faces: &mut Vec<[u32; 3]>,
        edges: &mut FaceEdges,
        tags: &mut Vec<u8>,
        stats: &mut CompleteStats,
        mut marks: Option<&mut Marks>,
    ) -> Option<HoleStats> {
        let Round {
            vertices,
            index,
            opts,
            mopts,
            hopts,
            part,
        } = *self;
        let scope = part.scope;
        let measured = |v: u32| {
            scope
                .measured
                .is_none_or(|m| m.get(v as usize) == Some(&true))
        };
        let nv = vertices.len();
        let b0 = edges.boundary_edge_count();
        let loops = loops_from_boundary_edges(nv, edges.boundary_edges());
        let mut on_hole = vec![false; nv];
        let mut n_loops = 0;
        let short = |l: &&Vec<u32>| {
            l.len() <= hopts.max_hole
                && l.iter().all(|&v| measured(v))
                && part.allow.is_none_or(|a| a(l))
        };
        for lp in loops.iter().filter(short) {
            n_loops += 1;
            for &v in lp {
                on_hole[v as usize] = true;
            }
        }
        if n_loops == 0 {
            return None;
        }
        let saved = Snapshot::take(faces, tags, stats, edges, marks.as_deref());
        let removed = remesh_around(
            vertices,
            faces,
            edges,
            tags,
            index,
            &on_hole,
            opts,
            mopts,
            stats,
            scope,
            marks.as_deref_mut(),
        );
        let fillable =
            |lp: &[u32]| lp.iter().all(|&v| measured(v)) && part.allow.is_none_or(|a| a(lp));
        let h = fill_holes_where(vertices, faces, hopts, fillable);
        tags.resize(faces.len(), HOLE_FILLING);
        // hole filling only appended faces
        edges.append(faces);
        if edges.boundary_edge_count() < b0 {
            stats.reopened_loops += n_loops;
            stats.reopened_faces += removed;
            Some(h)
        } else {
            saved.restore(faces, tags, stats, edges, marks);
            None
        }
    }
}
