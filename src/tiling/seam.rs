//! The final seam pass, after the sweep: the in-memory finishing stages (geometric proposals,
//! crack cuts with erosion, hole filling, the long crack fill) run once more around the
//! boundary loops that run through several tiles. No tile saw such a loop whole, so none could
//! measure it, cut it, erode it or fill it; here each is seen whole with the points around it.
//!
//! * **Where** (`seam_boundary`): the loops come from the tiles' once-used edges; a batch is the
//!   core cells around some of them. Its points are read back tile by tile (the tiles whose
//!   cells it meets, one cell more than the core; of that ring only the vertices of the core's
//!   faces are kept), its faces are the final faces with a vertex in the core (one pass over
//!   the final faces, [`FinalFaces`], with the earlier batches' edits applied).
//! * **Rules**: a core vertex has all its faces here; only triangles of core vertices are
//!   added, only faces of core vertices are removed (erosion), only loops of core vertices
//!   are measured and filled, as a tile works within its settled vertices. Windings are each
//!   face's fragment root's (`fragments`) and the roots are the orientation groups; added
//!   faces start fragments tied to their neighbours', removed faces take their volume out,
//!   so the final flips stay outward and consistent.
//! * **Result** ([`SeamEdits`]): the faces removed (by sorted key) and added, each with its
//!   fragment, source and owner tile (of its smallest vertex), applied by every route.
//!
//! Memory: the once-used edges, one batch at a time (a core within `seam_boundary`'s cap, the
//! ring only as its faces' vertices), the edits; freed pages go back between batches.

use super::engine::TilingStats;
use super::finalise::{sorted, survivors};
use super::fragments::{join_conflicts, orient_added, Fragments};
use super::heap::release_free_memory;
use super::options::EngineOptions;
use super::plan::TilePlan;
use super::seam_boundary::{cell_counts, SeamBatch, SeamBoundary};
use super::seam_points::Vertices;
use super::source::TileSource;
use crate::mesh::complete::{cut_cracks, geometric, CompleteStats, Scope, GEOMETRIC, HOLE_FILLING};
use crate::mesh::proposals::PointIndex;
use crate::mesh::remesh::Marks;
use crate::mesh::reopen::{reopen_holes, Part};
use crate::mesh::shadows::{fill_shadow_keys, Parts};
use crate::mesh::{cracks::fill_crack_holes, edges::FaceEdges};
use crate::mesh::{fill_holes_where, FaceSources, HoleOptions, HoleStats};
use crate::pipeline::MeshError;
use crate::progress::StageTimes;
use glam::DVec3;
use std::collections::BTreeMap;
use std::io;

/// The final faces of a sweep, in tile order.
pub trait FinalFaces {
    /// Calls `f` with every face (stored winding), its winding fragment and its source.
    fn scan(&mut self, f: &mut dyn FnMut([u32; 3], u32, u8) -> io::Result<()>) -> io::Result<()>;
}

/// A face the pass added.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AddedFace {
    /// Global indices, stored winding of `frag`.
    pub face: [u32; 3],
    pub frag: u32,
    pub tag: u8,
    /// The tile whose file holds it (the tile of its smallest vertex index).
    pub tile: u32,
    /// Coordinates of `face`'s vertices.
    pub coords: [[f64; 3]; 3],
}

/// What the pass changed (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct SeamEdits {
    /// Sorted keys of the sweep's faces the pass removed.
    removed: std::collections::BTreeSet<[u32; 3]>,
    /// Faces added, by sorted key, in the order they were added.
    added: BTreeMap<[u32; 3], (u64, AddedFace)>,
    next: u64,
}

impl SeamEdits {
    /// Whether the sweep's face `f` (any winding) was removed.
    pub fn is_removed(&self, f: &[u32; 3]) -> bool {
        !self.removed.is_empty() && self.removed.contains(&sorted(*f))
    }

    pub fn removed(&self) -> usize {
        self.removed.len()
    }

    /// The added faces in the order they were added.
    pub fn added(&self) -> Vec<AddedFace> {
        let mut a: Vec<(u64, AddedFace)> = self.added.values().copied().collect();
        a.sort_unstable_by_key(|x| x.0);
        a.into_iter().map(|x| x.1).collect()
    }

    /// Faces of the mesh after the pass when the sweep left `n`.
    pub fn faces_after(&self, n: u64) -> u64 {
        n - self.removed.len() as u64 + self.added.len() as u64
    }

    /// The faces after the edits: the sweep's that stay (in their order), then the added ones.
    pub fn scan(
        &self,
        base: &mut dyn FinalFaces,
        f: &mut dyn FnMut([u32; 3], u32, u8) -> io::Result<()>,
    ) -> io::Result<()> {
        self.scan_touching(base, &|_| true, f)
    }

    /// [`Self::scan`] of only the faces `touches` accepts (tested before the removed ones are
    /// looked up: the pass scans every face once per batch and keeps few).
    pub fn scan_touching(
        &self,
        base: &mut dyn FinalFaces,
        touches: &dyn Fn(&[u32; 3]) -> bool,
        f: &mut dyn FnMut([u32; 3], u32, u8) -> io::Result<()>,
    ) -> io::Result<()> {
        base.scan(
            &mut |t, fr, tag| match touches(&t) && !self.is_removed(&t) {
                true => f(t, fr, tag),
                false => Ok(()),
            },
        )?;
        self.added()
            .iter()
            .filter(|a| touches(&a.face))
            .try_for_each(|a| f(a.face, a.frag, a.tag))
    }

    fn remove(&mut self, face: [u32; 3]) {
        let k = sorted(face);
        if self.added.remove(&k).is_none() {
            self.removed.insert(k);
        }
    }

    fn add(&mut self, a: AddedFace) {
        self.added.insert(sorted(a.face), (self.next, a));
        self.next += 1;
    }
}

/// Times a batch's reopening is redone without the loops near the odd winding cycles it made.
const REOPEN_RETRIES: usize = 3;
/// Loops with a vertex within this many times a conflicting edge's length of its ends are left
/// alone by the next try (reopening re-meshes a few spacings around a loop).
const DENY_REACH: f64 = 6.0;

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    DVec3::from_array(a).distance_squared(DVec3::from_array(b))
}

/// Counters of the pass.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SeamStats {
    /// Boundary edges of the mesh the sweep left (before the pass).
    pub boundary_before: usize,
    /// Boundary components whose vertices lie in two tiles or more.
    pub components: usize,
    pub batches: usize,
    /// Most points and faces one batch held.
    pub max_batch_points: usize,
    pub max_batch_faces: usize,
    /// Faces removed and added (net, after all batches).
    pub removed: usize,
    pub added: usize,
    /// The completion stages' counters, summed over the batches.
    pub complete: CompleteStats,
    /// Loops closed by hole filling (small ones and cracks).
    pub filled: usize,
    /// Shadow loops closed (`mesh::shadows`).
    pub shadows: usize,
    /// Reopenings done again without the loops near an odd winding cycle they made (see
    /// `fragments::join_conflicts`).
    pub reopen_retries: usize,
}

/// Runs the pass over the final faces of a sweep (see the module docs). `boundary` holds every
/// tile's once-used edges, `frags` the sweep's fragments (added faces get new ones);
/// `sources` is updated. Deterministic on the final faces and the points.
pub(crate) fn seam_pass(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    faces: &mut dyn FinalFaces,
    boundary: &mut SeamBoundary,
    frags: &mut Fragments,
    eo: &EngineOptions,
    sources: &mut FaceSources,
) -> Result<(SeamEdits, SeamStats), MeshError> {
    let mut edits = SeamEdits::default();
    let mut stats = SeamStats::default();
    let c = &eo.assemble.complete;
    if !c.proposals && !c.close_cracks {
        return Ok((edits, stats));
    }
    let short_max = if c.proposals && c.reopen_rounds > 0 {
        eo.assemble.max_hole
    } else {
        0
    };
    let shadows = match c.close_shadows {
        true => sweep_shadows(boundary, faces, eo)?,
        false => Vec::new(),
    };
    let counts = cell_counts(plan, source).map_err(read_err)?;
    let (batches, n_boundary) = boundary.batches(plan, &counts, short_max, &shadows);
    drop(counts);
    stats.boundary_before = n_boundary;
    stats.components = batches.iter().map(|b| b.components).sum();
    stats.batches = batches.len();
    release_free_memory(); // the sweep's buffers, then each batch's, are dropped by now
    for b in &batches {
        if eo.cancelled() {
            return Err(MeshError::Cancelled);
        }
        let mut ctx = Batch {
            plan,
            eo,
            shadows: &shadows,
            edits: &mut edits,
            frags,
            stats: &mut stats,
            sources,
        };
        ctx.run(source, faces, b)?;
        release_free_memory();
    }
    frags.take_log();
    stats.removed = edits.removed();
    stats.added = edits.added.len();
    Ok((edits, stats))
}

/// After the sweep: the seam pass (its counters into `stats`, its time into the `assemble`
/// stage), then the final flip of every fragment. Returns the edits and the flips.
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish_sweep(
    plan: &TilePlan,
    source: &mut dyn TileSource,
    faces: &mut dyn FinalFaces,
    boundary: &mut SeamBoundary,
    mut frags: Fragments,
    eo: &EngineOptions,
    stats: &mut TilingStats,
    times: &mut StageTimes,
) -> Result<(SeamEdits, Vec<bool>), MeshError> {
    let t = std::time::Instant::now();
    let (edits, seam) = seam_pass(
        plan,
        source,
        faces,
        boundary,
        &mut frags,
        eo,
        &mut stats.sources,
    )?;
    stats.faces = edits.faces_after(stats.faces as u64) as usize;
    stats.winding_conflicts = frags.conflicts;
    stats.seam = seam;
    stats.seam_seconds = t.elapsed().as_secs_f64();
    times.add("assemble", stats.seam_seconds);
    Ok((edits, frags.final_flips()))
}

fn read_err(e: io::Error) -> MeshError {
    MeshError::Tiling(format!("reading the final faces: {e}"))
}

/// The shadows of the sweep's mesh (`mesh::shadows`), by smallest vertex: its long loops
/// measured from the boundary, its parts from one pass over the final faces (and one more
/// to count them).
fn sweep_shadows(
    boundary: &mut SeamBoundary,
    faces: &mut dyn FinalFaces,
    eo: &EngineOptions,
) -> Result<Vec<u32>, MeshError> {
    let loops = boundary.long_loops(eo.assemble.max_hole);
    if loops.is_empty() {
        return Ok(Vec::new());
    }
    let mut parts = Parts::new();
    faces
        .scan(&mut |t, _, _| {
            parts.join(t);
            Ok(())
        })
        .map_err(read_err)?;
    faces
        .scan(&mut |t, _, _| {
            parts.tally(t);
            Ok(())
        })
        .map_err(read_err)?;
    Ok(parts.shadow_keys(&loops, &eo.assemble.complete.shadow))
}

struct Batch<'a, 'b> {
    plan: &'a TilePlan,
    eo: &'a EngineOptions<'b>,
    /// Smallest global vertex of each shadow loop, ascending.
    shadows: &'a [u32],
    edits: &'a mut SeamEdits,
    frags: &'a mut Fragments,
    stats: &'a mut SeamStats,
    sources: &'a mut FaceSources,
}

impl Batch<'_, '_> {
    fn run(
        &mut self,
        source: &mut dyn TileSource,
        faces: &mut dyn FinalFaces,
        b: &SeamBatch,
    ) -> Result<(), MeshError> {
        let mut vs = Vertices::read(self.plan, source, b)?;
        // the faces at core vertices, as the sweep and the earlier batches left them
        let (mut stored, mut gfrag, mut gtag) = (Vec::new(), Vec::new(), Vec::new());
        let touches = |t: &[u32; 3]| t.iter().any(|&g| vs.is_core(g));
        self.edits
            .scan_touching(faces, &touches, &mut |t, fr, tag| {
                stored.push(t);
                gfrag.push(fr);
                gtag.push(tag);
                Ok(())
            })
            .map_err(read_err)?;
        vs.keep_referenced(&stored);
        let st = &mut *self.stats;
        st.max_batch_points = st.max_batch_points.max(vs.n_points);
        st.max_batch_faces = st.max_batch_faces.max(stored.len());
        // in their fragment root's winding, the roots as orientation groups
        let mut given: Vec<[u32; 3]> = Vec::with_capacity(stored.len());
        let mut groups: Vec<u32> = Vec::with_capacity(stored.len());
        for (t, &fr) in stored.iter().zip(&gfrag) {
            let mut l = t.map(|g| vs.local_or_add(g));
            let (root, flipped) = self.frags.find(fr);
            if flipped {
                l.swap(1, 2);
            }
            given.push(l);
            groups.push(root);
        }
        let (coords, core) = (&vs.coords, &vs.core);
        let keep: Vec<bool> = given
            .iter()
            .map(|t| t.iter().any(|&l| !core[l as usize]))
            .collect();
        let accept = |t: [u32; 3]| t.iter().all(|&l| core.get(l as usize) == Some(&true));
        let scope = Scope {
            accept: Some(&accept),
            groups: Some(&groups),
            keep: Some(&keep),
            measured: Some(core),
            seedable: Some(core),
        };
        let a = &self.eo.assemble;
        let c = &a.complete;
        let mopts = a.manifold_options();
        let index = PointIndex::new(coords);
        // with room for the faces the stages add: grown by doubling, it held twice the faces
        let mut work = Vec::with_capacity(given.len() + given.len() / 8);
        work.extend_from_slice(&given);
        // the source of each face of `work` (given faces: 0, never recorded)
        let mut tags = vec![0u8; work.len()];
        let mut cs = CompleteStats::default();
        let (mut edges, h) = (FaceEdges::new(coords.len(), &work), a.max_hole);
        if c.proposals {
            let e = &mut edges;
            geometric(coords, &mut work, e, &index, h, c, &mopts, &mut cs, scope);
            tags.resize(work.len(), GEOMETRIC);
        }
        if c.close_cracks {
            let (e, t) = (&mut edges, &mut tags);
            cut_cracks(
                coords, &mut work, e, t, &index, h, c, &mopts, &mut cs, scope,
            );
        }
        let hopts = HoleOptions {
            max_hole: a.max_hole,
            min_dihedral_deg: a.min_dihedral_deg,
            ..Default::default()
        };
        let all_core = |lp: &[u32]| lp.iter().all(|&l| core[l as usize]);
        let mut h = fill_holes_where(coords, &mut work, &hopts, all_core);
        if c.close_cracks {
            let ch = fill_crack_holes(
                coords,
                &mut work,
                &index,
                &hopts,
                &c.crack,
                Some(core),
                all_core,
            );
            h.filled += ch.filled + ch.partially_filled;
        }
        tags.resize(work.len(), HOLE_FILLING);
        if c.proposals {
            // re-meshing where sheets meet (a wall's foot in a doorway, both floors against
            // it) can tie the windings of one fragment into an odd cycle, which no final flip
            // undoes (inconsistent edges): then reopening is done again without the loops
            // near the cycle, and after REOPEN_RETRIES not at all
            let before = (work.clone(), tags.clone(), cs.clone(), h.clone());
            let mut denied: Vec<([f64; 3], f64)> = Vec::new();
            for attempt in 0..=REOPEN_RETRIES {
                self.reopen(
                    coords, &index, &given, &groups, &keep, &mut work, &mut tags, &mut cs, &mut h,
                    scope, &denied,
                );
                let twists = self.twists(&given, &groups, &work);
                if twists.is_empty() {
                    break;
                }
                (work, tags, cs, h) = before.clone();
                self.stats.reopen_retries += 1;
                if attempt == REOPEN_RETRIES {
                    break;
                }
                for (x, y) in twists {
                    let (p, q) = (coords[x as usize], coords[y as usize]);
                    let r2 = DENY_REACH * DENY_REACH * dist2(p, q);
                    denied.extend([(p, r2), (q, r2)]);
                }
            }
        }
        if c.close_shadows {
            // loops are named by their smallest vertex; core vertices are points, whose local
            // order is the global one
            let keys: Vec<u32> = self
                .shadows
                .iter()
                .filter_map(|&g| vs.local(g))
                .filter(|&l| core[l as usize])
                .collect();
            let d = a.min_dihedral_deg;
            let sh = fill_shadow_keys(coords, &mut work, &keys, d, &c.shadow, all_core);
            self.stats.shadows += sh.filled + sh.partially_filled;
            tags.resize(work.len(), HOLE_FILLING);
        }
        let (alive, n_kept) = survivors(&given, &work);
        self.stats.complete.add(&cs);
        self.stats.filled += h.filled + h.partially_filled;
        // the kept faces in their windings, the new ones wound against them
        let mut out: Vec<[u32; 3]> = (0..given.len())
            .filter(|&f| alive[f])
            .map(|f| given[f])
            .collect();
        let n_out = out.len();
        out.extend_from_slice(&work[n_kept..]);
        orient_added(&mut out, n_out);
        self.record(
            &vs,
            &stored,
            &gfrag,
            &gtag,
            &alive,
            &out[n_out..],
            &tags[n_kept..],
        );
        Ok(())
    }

    /// The edges where `work` (the given faces still there, then new ones) would record a
    /// winding conflict when joined (see [`join_conflicts`]).
    fn twists(&self, given: &[[u32; 3]], groups: &[u32], work: &[[u32; 3]]) -> Vec<(u32, u32)> {
        let (alive, n_kept) = survivors(given, work);
        let kept: Vec<usize> = (0..given.len()).filter(|&f| alive[f]).collect();
        let faces: Vec<[u32; 3]> = kept.iter().map(|&f| given[f]).collect();
        let roots: Vec<u32> = kept.iter().map(|&f| groups[f]).collect();
        join_conflicts(&faces, &roots, &work[n_kept..])
    }

    /// Reopens the short loops left open (`mesh::reopen`) where every face around them belongs
    /// to one fragment: there the given windings agree, so the faces meshed again can be wound
    /// with all of them (around faces of several fragments, removing and re-adding faces could
    /// tie fragments against the windings they are flipped to at the end).
    #[allow(clippy::too_many_arguments)]
    fn reopen(
        &self,
        coords: &[[f64; 3]],
        index: &PointIndex,
        given: &[[u32; 3]],
        groups: &[u32],
        keep: &[bool],
        work: &mut Vec<[u32; 3]>,
        tags: &mut Vec<u8>,
        cs: &mut CompleteStats,
        h: &mut HoleStats,
        scope: Scope,
        denied: &[([f64; 3], f64)],
    ) {
        let a = &self.eo.assemble;
        let (alive, n_kept) = survivors(given, work);
        // the marks of the given faces still there, in `work`'s order
        let mut marks = Marks::default();
        for f in (0..given.len()).filter(|&f| alive[f]) {
            marks.groups.push(groups[f]);
            marks.keep.push(keep[f]);
        }
        debug_assert_eq!(marks.groups.len(), n_kept);
        // per vertex: the one fragment of its faces (u32::MAX: several, or a face of this batch)
        const MIXED: u32 = u32::MAX - 1;
        let mut root = vec![u32::MAX; coords.len()];
        for (f, t) in work.iter().enumerate() {
            let g = marks.groups.get(f).copied().unwrap_or(MIXED);
            for &v in t {
                let r = &mut root[v as usize];
                *r = if *r == u32::MAX || *r == g { g } else { MIXED };
            }
        }
        // per vertex: whether it has a face, and whether a face at it joins vertices of
        // different roots (then not all its neighbours share its root)
        let (mut has_face, mut mixed_at) = (vec![false; coords.len()], vec![false; coords.len()]);
        for t in work.iter() {
            let r = root[t[0] as usize];
            let mixed = t.iter().any(|&v| root[v as usize] != r);
            for &v in t {
                has_face[v as usize] = true;
                mixed_at[v as usize] |= mixed;
            }
        }
        // every neighbour of every loop vertex (the vertices of its faces) has the first
        // vertex's root
        let one_fragment = |lp: &[u32]| {
            let r0 = root[lp[0] as usize];
            r0 < MIXED
                && lp.iter().all(|&v| {
                    let v = v as usize;
                    let clear = denied.iter().all(|&(c, r2)| dist2(coords[v], c) > r2);
                    has_face[v] && !mixed_at[v] && root[v] == r0 && clear
                })
        };
        let hopts = HoleOptions {
            max_hole: a.max_hole,
            min_dihedral_deg: a.min_dihedral_deg,
            ..Default::default()
        };
        // and only faces within one fragment's region are added
        let within = |t: [u32; 3]| {
            let r0 = root[t[0] as usize];
            r0 < MIXED
                && t.iter().all(|&v| root[v as usize] == r0)
                && scope.accept.is_none_or(|acc| acc(t))
        };
        let part = Part {
            scope: Scope {
                accept: Some(&within),
                ..scope
            },
            allow: Some(&one_fragment),
        };
        let mopts = a.manifold_options();
        let c = &a.complete;
        let m = Some(&mut marks);
        reopen_holes(coords, work, tags, index, c, &mopts, &hopts, cs, h, part, m);
    }

    /// Records the batch's removals and additions in the edits, the fragments and the sources.
    #[allow(clippy::too_many_arguments)]
    fn record(
        &mut self,
        vs: &Vertices,
        stored: &[[u32; 3]],
        gfrag: &[u32],
        gtag: &[u8],
        alive: &[bool],
        new: &[[u32; 3]],
        new_tags: &[u8],
    ) {
        let p = |g: u32| vs.coords[vs.local(g).unwrap_or(0) as usize];
        let mut join_faces: Vec<[u32; 3]> = Vec::with_capacity(stored.len() + new.len());
        let mut join_frags: Vec<u32> = Vec::with_capacity(stored.len() + new.len());
        for f in 0..stored.len() {
            if alive[f] {
                join_faces.push(stored[f]);
                join_frags.push(gfrag[f]);
                continue;
            }
            let t = stored[f];
            self.edits.remove(t);
            self.sources.uncount(gtag[f]);
            // its volume leaves its fragment (the outward flips follow the faces that stay)
            self.frags.add_volume(gfrag[f], [p(t[0]), p(t[2]), p(t[1])]);
        }
        for (i, l) in new.iter().enumerate() {
            let t = l.map(|l| vs.global[l as usize]);
            let tag = new_tags[i];
            let nf = self.frags.add();
            self.frags.add_volume(nf, t.map(p));
            let smallest = t.iter().copied().min().unwrap_or(0);
            self.edits.add(AddedFace {
                face: t,
                frag: nf,
                tag,
                tile: self.plan.tile_of(&p(smallest)),
                coords: t.map(p),
            });
            self.sources.count(tag);
            join_faces.push(t);
            join_frags.push(nf);
        }
        // the new faces' fragments are tied to their neighbours' by the edges they share
        self.frags.join_shared_edges(&join_faces, &join_frags);
    }
}
