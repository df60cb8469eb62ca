//! Finalisation of one tile, once its soup is complete, in named steps:
//!
//! 1. [`TileSoup::gather`]: the tile's own triangles, and as *competitors* the pending
//!    triangles of later tiles at its vertices (they take part in the selection, as in a
//!    selection over the whole cloud, but their own tiles decide them).
//! 2. [`Local::new`]: the neighbourhood in local indices, with the final faces of earlier tiles
//!    at the soup's vertices and at their neighbours (**stitching**: those are never removed
//!    nor re-wound).
//! 3. [`select`]: manifold selection around the fixed faces, windings free across fragments
//!    (see `fragments`), each new face given its component's fragment; no fold sharper than
//!    `TILE_MIN_DIHEDRAL_DEG` (a fold would tie windings the wrong way round).
//! 4. [`complete_owned`]: the in-memory completion stages (`mesh::complete`: second chance,
//!    geometric proposals, crack cuts and crack erosion) over the tile's neighbourhood, the
//!    fixed faces and the competitors the selection accepted taken as they are (erosion
//!    removes only the tile's own new faces), their fragment roots as orientation groups; only triangles whose vertices' stars are complete and that the tile owns (owner
//!    rule of `route`) or whose vertices are all settled (see 5) are added.
//! 5. [`fill_settled_holes`]: hole filling over fixed and new faces, only of loops whose
//!    vertices are *settled* (no pending triangle touches them and every tile that could add
//!    one is detected).
//! 6. [`keep_single_fans`]: dropping competitors can split a vertex's fan; the fan with the
//!    fixed faces (else the largest) is kept, so final faces stay vertex-manifold.
//! 7. [`record`]: the tile's final faces, their vertices, and the lost triangles handed on
//!    to the competitors' tiles (`route::carry_lost`).

use super::checkpoint::FinalRecord;
use super::fixed::Fixed;
use super::fragments::{orient_added, Fragments};
use super::options::{EngineOptions, TILE_MIN_DIHEDRAL_DEG};
use super::plan::TilePlan;
use super::route::{carry_lost, Routing};
use super::tile_soup::TileSoup;
use crate::mesh::complete::{cut_cracks, geometric, second_chance, CompleteStats, Scope};
use crate::mesh::complete::{CONFIDENT, GEOMETRIC, HOLE_FILLING, SECOND_CHANCE};
use crate::mesh::cracks::fill_crack_holes;
use crate::mesh::edges::FaceEdges;
use crate::mesh::proposals::PointIndex;
use crate::mesh::topo::{fx_map_with_capacity, FxMap};
use crate::mesh::{
    enforce_manifold_keep, fill_holes_where, select_manifold_free_winding, Crowding, HoleOptions,
    HoleStats, ManifoldOptions, TriangleSoup,
};
use std::time::Instant;

/// What the finalisation of a tile reads besides the tile's own triangles.
pub struct Context<'a> {
    pub plan: &'a TilePlan,
    pub eo: &'a EngineOptions<'a>,
    /// Final faces of earlier tiles.
    pub fixed: &'a Fixed,
    /// Per tile, the tiles reaching it that are not detected yet (0: its soup is complete).
    pub undetected: &'a [u32],
}

/// Counters of one finalisation.
#[derive(Debug, Default)]
pub struct FinaliseCounts {
    pub soup_triangles: usize,
    /// Fixed faces the selection could not seed (expected 0).
    pub fixed_refused: usize,
    /// Vertices whose fixed faces were read though some were not kept (`Fixed::missed`;
    /// expected 0).
    pub fixed_missed: usize,
    pub holes: HoleStats,
    /// Long crack loops closed by hole filling (after `holes`).
    pub crack_holes: HoleStats,
    /// Completion stages (second chance, proposals, crack cuts) on the tile's own triangles.
    pub complete: CompleteStats,
    /// New faces removed to keep vertices single-fanned at seams.
    pub seam_removed: usize,
    pub seconds: FinaliseSeconds,
}

/// Seconds of each finalisation step (summed over tiles by the engine; `-v` prints them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FinaliseSeconds {
    /// Gathering the soup and its neighbourhood (`TileSoup::gather`, `Local::new`).
    pub gather: f64,
    pub select: f64,
    /// Second chance, proposals and cracks (`complete_owned`).
    pub complete: f64,
    pub fill: f64,
    /// `keep_single_fans` and `record`.
    pub record: f64,
}

impl FinaliseSeconds {
    pub fn add(&mut self, o: &FinaliseSeconds) {
        self.gather += o.gather;
        self.select += o.select;
        self.complete += o.complete;
        self.fill += o.fill;
        self.record += o.record;
    }
}

/// Finalises tile `tf`: takes its pending triangles out of `routing` and returns its record
/// (faces, fragments and the fragment operations logged in `frags`, triangles handed on).
pub fn finalise_tile(
    ctx: &Context,
    tf: usize,
    routing: &mut Routing,
    frags: &mut Fragments,
) -> (FinalRecord, FinaliseCounts) {
    let mut counts = FinaliseCounts::default();
    let mut clock = Instant::now();
    let mut lap = || {
        std::mem::replace(&mut clock, Instant::now())
            .elapsed()
            .as_secs_f64()
    };
    let soup = TileSoup::gather(routing, tf, ctx.eo.assemble.confident_threshold);
    counts.soup_triangles = soup.own.len() + soup.low.len();
    let local = Local::new(&soup, ctx.fixed, &mut counts);
    let gather = lap();
    let mut sel = select(&local, &soup, frags, ctx.eo, &mut counts);
    let select_s = lap();
    complete_owned(ctx, tf, &local, routing, &mut sel, frags, &mut counts);
    let complete = lap();
    fill_settled_holes(ctx, &local, routing, &mut sel, frags, &mut counts);
    let fill = lap();
    let alive = keep_single_fans(&local, &sel, &mut counts);
    let rec = record(&local, &soup, &sel, &alive, frags);
    counts.seconds = FinaliseSeconds {
        gather,
        select: select_s,
        complete,
        fill,
        record: lap(),
    };
    (rec, counts)
}

/// The tile's neighbourhood in local indices: the soup's vertices and those of the fixed faces
/// around them.
struct Local {
    /// Global index of each local vertex, ascending.
    verts: Vec<u32>,
    coords: Vec<[f64; 3]>,
    /// Own triangles and competitors.
    soup: TriangleSoup,
    /// Own second-chance triangles.
    low: TriangleSoup,
    /// Fixed faces at the soup's vertices and at their fixed neighbours, as stored.
    fixed: Vec<[u32; 3]>,
    fixed_frag: Vec<u32>,
    /// Vertices whose fixed faces are all in `fixed` (soup vertices and their neighbours).
    complete: Vec<bool>,
}

impl Local {
    fn new(soup: &TileSoup, fixed: &Fixed, counts: &mut FinaliseCounts) -> Local {
        let mut all = soup.all();
        let mut low = TriangleSoup {
            triangles: soup.low.clone(),
            dropped: 0,
        };
        let mut soup_verts: Vec<u32> = all.triangles.iter().flat_map(|t| t.key).collect();
        soup_verts.extend(low.triangles.iter().flat_map(|t| t.key));
        soup_verts.sort_unstable();
        soup_verts.dedup();
        let (codes, ring1) = fixed_faces_around(fixed, &soup_verts);
        counts.fixed_missed += fixed.missed(&soup_verts) + fixed.missed(&ring1);
        debug_assert_eq!(
            counts.fixed_missed, 0,
            "fixed faces read where some were not kept"
        );
        let fixed_global: Vec<[u32; 3]> = codes.iter().map(|&c| fixed.face(c)).collect();
        let fixed_frag: Vec<u32> = codes.iter().map(|&c| fixed.frag(c)).collect();
        let mut verts: Vec<u32> = soup_verts.clone();
        verts.extend(fixed_global.iter().flatten());
        verts.sort_unstable();
        verts.dedup();
        let coord = |v: u32| -> [f64; 3] {
            soup.own_coords
                .get(&v)
                .or_else(|| soup.comp_coords.get(&v))
                .copied()
                .or_else(|| fixed.coords.get(&v).map(|c| c.0))
                .unwrap_or([f64::NAN; 3])
        };
        let coords: Vec<[f64; 3]> = verts.iter().map(|&v| coord(v)).collect();
        let local = |v: u32| verts.binary_search(&v).map_or(u32::MAX, |i| i as u32);
        for t in all.triangles.iter_mut().chain(low.triangles.iter_mut()) {
            t.key = t.key.map(local);
        }
        let complete: Vec<bool> = verts
            .iter()
            .map(|v| soup_verts.binary_search(v).is_ok() || ring1.binary_search(v).is_ok())
            .collect();
        Local {
            fixed: fixed_global.iter().map(|f| f.map(local)).collect(),
            verts,
            coords,
            soup: all,
            low,
            fixed_frag,
            complete,
        }
    }

    fn global(&self, l: u32) -> u32 {
        self.verts[l as usize]
    }
}

/// Codes of the fixed faces at `verts` and at their fixed neighbours (sorted), with those
/// neighbours (ring 1, sorted).
fn fixed_faces_around(fixed: &Fixed, verts: &[u32]) -> (Vec<u64>, Vec<u32>) {
    let mut codes: Vec<u64> = Vec::new();
    let mut ring1: Vec<u32> = Vec::new();
    for v in verts {
        if let Some(list) = fixed.vfaces.get(v) {
            for &code in list {
                codes.push(code);
                ring1.extend(fixed.face(code));
            }
        }
    }
    ring1.sort_unstable();
    ring1.dedup();
    for v in &ring1 {
        if let Some(list) = fixed.vfaces.get(v) {
            codes.extend_from_slice(list);
        }
    }
    codes.sort_unstable();
    codes.dedup();
    (codes, ring1)
}

/// The faces around the tile after selection (local indices): the fixed ones first, then the
/// new ones, each with its winding fragment.
struct Selection {
    faces: Vec<[u32; 3]>,
    frags: Vec<u32>,
    /// Source of each face (`mesh::complete` tags).
    tags: Vec<u8>,
    n_fixed: usize,
    /// Competitors the selection accepted (global sorted keys): their tiles decide them.
    won: Vec<[u32; 3]>,
    /// The same as selected (local indices, wound).
    won_tris: Vec<[u32; 3]>,
    /// Their selection labels (their windings agree within a label, as `faces`' do).
    won_labels: Vec<u32>,
    /// Fragment of each label with a fixed or new face.
    label_frag: FxMap<u32, u32>,
}

/// Manifold selection of the soup around the fixed faces. Fixed faces enter in their fragment
/// root's winding, grouped by root: relations between fragments known from earlier tiles bind,
/// unknown ones are free; the fixed faces then tie their fragments to their new component's.
fn select(
    local: &Local,
    soup: &TileSoup,
    frags: &mut Fragments,
    eo: &EngineOptions,
    counts: &mut FinaliseCounts,
) -> Selection {
    let a = &eo.assemble;
    let mopts = ManifoldOptions {
        min_dihedral_deg: a.min_dihedral_deg.max(TILE_MIN_DIHEDRAL_DEG),
        ..a.manifold_options()
    };
    let frozen: Vec<bool> = local.complete.iter().map(|&c| !c).collect();
    let mut fixed = local.fixed.clone();
    let mut fixed_group: Vec<u32> = Vec::with_capacity(fixed.len());
    let mut fixed_par: Vec<bool> = Vec::with_capacity(fixed.len());
    for (t, &fr) in fixed.iter_mut().zip(&local.fixed_frag) {
        let (root, flipped) = frags.find(fr);
        if flipped {
            t.swap(1, 2);
        }
        fixed_group.push(root);
        fixed_par.push(flipped);
    }
    let (sel, ms) = select_manifold_free_winding(
        &local.coords,
        &local.soup,
        &fixed,
        &fixed_group,
        &frozen,
        &mopts,
    );
    counts.fixed_refused += ms.fixed_refused;
    let mut label_frag: FxMap<u32, u32> = fx_map_with_capacity(64);
    let mut out = Selection {
        faces: Vec::with_capacity(sel.faces.len()),
        frags: Vec::with_capacity(sel.faces.len()),
        tags: Vec::new(),
        n_fixed: 0,
        won: Vec::new(),
        won_tris: Vec::new(),
        won_labels: Vec::new(),
        label_frag: FxMap::default(),
    };
    for f in sel.faces.iter().filter(|f| f.fixed.is_some()) {
        let nf = *label_frag.entry(f.label).or_insert_with(|| frags.add());
        let i = f.fixed.unwrap_or(0) as usize;
        frags.union(nf, local.fixed_frag[i], f.flipped ^ fixed_par[i]);
        out.faces.push(f.tri);
        out.frags.push(nf);
    }
    out.n_fixed = out.faces.len();
    for f in sel.faces.iter().filter(|f| f.fixed.is_none()) {
        let mut k = f.tri.map(|l| local.global(l));
        k.sort_unstable();
        if soup.tentative.contains(&k) {
            out.won.push(k);
            out.won_tris.push(f.tri);
            out.won_labels.push(f.label);
            continue;
        }
        out.faces.push(f.tri);
        out.frags
            .push(*label_frag.entry(f.label).or_insert_with(|| frags.add()));
    }
    out.label_frag = label_frag;
    out.tags = vec![CONFIDENT; out.faces.len()];
    out
}

/// Orientation group of each face of `sel` and then of each accepted competitor: the root of
/// its fragment, or for competitors of a label without fragment a group of their own. Faces
/// of one root may be connected only through faces of earlier tiles this tile does not hold,
/// yet their windings are tied: the completion stages must treat them as one component (a
/// face joining them the other way round would make the surface non-orientable and leave
/// inconsistently wound edges after the final flips).
fn orientation_groups(sel: &Selection, frags: &mut Fragments) -> Vec<u32> {
    let mut group: Vec<u32> = sel.frags.iter().map(|&fr| frags.find(fr).0).collect();
    let mut own: FxMap<u32, u32> = fx_map_with_capacity(16);
    let next = frags.len() as u32;
    for label in &sel.won_labels {
        group.push(match sel.label_frag.get(label) {
            Some(&fr) => frags.find(fr).0,
            None => {
                let k = own.len() as u32;
                *own.entry(*label).or_insert(next + k)
            }
        });
    }
    group
}

/// The completion stages of the in-memory assembly (`mesh::complete`) on the tile's
/// neighbourhood: second chance (the tile's own cells below the threshold), geometric
/// proposals, crack cuts and crack erosion, which may remove and remesh the tile's own new
/// faces around a crack. The fixed faces and the competitors the selection accepted are the
/// mesh they grow and stay as they are. Offered: the triangles the
/// tile owns (smallest vertex in the tile) with every vertex's star complete, and any other
/// one whose three vertices are settled (see [`settled`]: no later selection can add a face
/// there, so it preempts no candidate, and no later tile can offer it without seeing it as
/// fixed); seams are thus finished by the last tile that touches them, as in memory. The
/// added faces are wound against their orientation groups, each starts a fragment.
fn complete_owned(
    ctx: &Context,
    tf: usize,
    local: &Local,
    routing: &Routing,
    sel: &mut Selection,
    frags: &mut Fragments,
    counts: &mut FinaliseCounts,
) {
    let a = &ctx.eo.assemble;
    let c = &a.complete;
    if local.low.is_empty() && !c.proposals && !c.close_cracks {
        return;
    }
    let mopts = a.manifold_options();
    let lv = &local.coords;
    let plan = ctx.plan;
    let owned = |t: [u32; 3]| -> bool {
        let m = t.iter().copied().min().unwrap_or(u32::MAX) as usize;
        t.iter().all(|&l| {
            local.complete.get(l as usize).copied().unwrap_or(false)
                && lv[l as usize].iter().all(|x| x.is_finite())
        }) && (plan.tile_of(&lv[m]) as usize == tf
            || t.iter().all(|&l| settled(ctx, local, routing, l)))
    };
    let mut faces = sel.faces.clone();
    faces.extend_from_slice(&sel.won_tris);
    let n0 = faces.len();
    let given = faces.clone();
    let groups = orientation_groups(sel, frags);
    // crack erosion may remove the tile's own new faces, never the fixed ones nor the
    // competitors (their tiles decide them)
    let keep: Vec<bool> = (0..n0)
        .map(|f| f < sel.n_fixed || f >= sel.faces.len())
        .collect();
    let measured: Vec<bool> = (0..lv.len() as u32)
        .map(|l| settled(ctx, local, routing, l))
        .collect();
    // a necessary condition of `owned`
    let seedable: Vec<bool> = (0..lv.len())
        .map(|l| local.complete[l] && lv[l].iter().all(|x| x.is_finite()))
        .collect();
    let scope = Scope {
        accept: Some(&owned),
        groups: Some(&groups),
        measured: Some(&measured),
        keep: Some(&keep),
        seedable: Some(&seedable),
    };
    let st = &mut counts.complete;
    // one edge index for the completion stages (each appends the faces added before it)
    let mut edges = FaceEdges::new(lv.len(), &faces);
    if !local.low.is_empty() {
        let low = local.low.clone();
        second_chance(lv, &mut faces, &mut edges, low, &mopts, st, scope);
    }
    let mut second: Vec<[u32; 3]> = faces[n0..].iter().map(|&t| sorted(t)).collect();
    second.sort_unstable();
    if c.proposals || c.close_cracks {
        let index = PointIndex::new(lv);
        if c.proposals {
            let e = &mut edges;
            geometric(lv, &mut faces, e, &index, a.max_hole, c, &mopts, st, scope);
        }
        if c.close_cracks {
            let mut tags = vec![0u8; faces.len()];
            cut_cracks(
                lv, &mut faces, &mut edges, &mut tags, &index, a.max_hole, c, &mopts, st, scope,
            );
        }
    }
    let (alive, n_kept) = survivors(&given, &faces);
    debug_assert!(
        alive[sel.faces.len()..].iter().all(|&a| a),
        "competitors stay"
    );
    drop_eroded(sel, &alive);
    let n_sel = sel.faces.len();
    for &t in &faces[n_kept..] {
        sel.faces.push(t);
        let first = second.binary_search(&sorted(t)).is_ok();
        sel.tags.push(if first { SECOND_CHANCE } else { GEOMETRIC });
    }
    orient_added(&mut sel.faces, n_sel);
    // their fragments are tied to their neighbours' by the shared edges (hole filling)
    sel.frags
        .extend((n_sel..sel.faces.len()).map(|_| frags.add()));
}

/// The vertices of `t` in ascending order (the key of a triangle whatever its winding).
pub(crate) fn sorted(mut t: [u32; 3]) -> [u32; 3] {
    t.sort_unstable();
    t
}

/// Which of the `given` faces (the first ones handed to the completion) are still there in
/// `after`, the faces it returns: erosion removes some and appends what it meshes again at
/// the end, so the survivors come first, in their order. A given triangle that erosion took
/// out and meshed again counts as new (its winding follows its new neighbours).
pub(crate) fn survivors(given: &[[u32; 3]], after: &[[u32; 3]]) -> (Vec<bool>, usize) {
    let mut alive = vec![false; given.len()];
    let (mut i, mut j) = (0, 0);
    while i < after.len() {
        let k = sorted(after[i]);
        while j < given.len() && sorted(given[j]) != k {
            j += 1;
        }
        if j == given.len() {
            break;
        }
        alive[j] = true;
        (i, j) = (i + 1, j + 1);
    }
    (alive, i)
}

/// Drops from `sel` its new faces that `alive` (see [`survivors`]) marks as gone.
fn drop_eroded(sel: &mut Selection, alive: &[bool]) {
    let alive = &alive[..sel.faces.len()];
    let mut keep = alive.iter();
    sel.frags.retain(|_| *keep.next().unwrap_or(&true));
    let mut keep = alive.iter();
    sel.tags.retain(|_| *keep.next().unwrap_or(&true));
    let mut keep = alive.iter();
    sel.faces.retain(|_| *keep.next().unwrap_or(&true));
}

/// Closes holes over the fixed and new faces whose loops are settled and complete; the fills
/// are wound like their neighbours, each starts a fragment, and fragments sharing an edge join.
fn fill_settled_holes(
    ctx: &Context,
    local: &Local,
    routing: &Routing,
    sel: &mut Selection,
    frags: &mut Fragments,
    counts: &mut FinaliseCounts,
) {
    let n_sel = sel.faces.len();
    let lv = &local.coords;
    let all_settled = |lp: &[u32]| lp.iter().all(|&l| settled(ctx, local, routing, l));
    let hopts = HoleOptions {
        max_hole: ctx.eo.assemble.max_hole,
        min_dihedral_deg: ctx.eo.assemble.min_dihedral_deg,
        ..Default::default()
    };
    counts.holes = fill_holes_where(lv, &mut sel.faces, &hopts, all_settled);
    let c = &ctx.eo.assemble.complete;
    if c.close_cracks {
        // as in memory: what is left of a near-planar crack, whatever its length
        let index = PointIndex::new(lv);
        let measured: Vec<bool> = (0..lv.len() as u32)
            .map(|l| settled(ctx, local, routing, l))
            .collect();
        counts.crack_holes = fill_crack_holes(
            lv,
            &mut sel.faces,
            &index,
            &hopts,
            &c.crack,
            Some(&measured),
            all_settled,
        );
    }
    orient_added(&mut sel.faces, n_sel);
    sel.tags.resize(sel.faces.len(), HOLE_FILLING);
    sel.frags
        .extend((n_sel..sel.faces.len()).map(|_| frags.add()));
    frags.join_shared_edges(&sel.faces, &sel.frags);
}

/// Whether local vertex `l` is *settled*: its star is complete here, no pending triangle
/// touches it and every tile that could add one is detected.
fn settled(ctx: &Context, local: &Local, routing: &Routing, l: u32) -> bool {
    let p = &local.coords[l as usize];
    local.complete[l as usize]
        && !routing.is_pending(local.global(l))
        && p.iter().all(|c| c.is_finite())
        && ctx.undetected[ctx.plan.tile_of(p) as usize] == 0
}

/// Which faces stay so that every vertex keeps a single fan: the fixed faces always, the new
/// ones unless they would split a fan (the face joining two fans may belong to a later tile).
fn keep_single_fans(local: &Local, sel: &Selection, counts: &mut FinaliseCounts) -> Vec<bool> {
    let n = sel.faces.len();
    let keep: Vec<bool> = (0..n).map(|f| f < sel.n_fixed).collect();
    let rank: Vec<u32> = (0..n as u32).collect();
    let mut alive = vec![true; n];
    counts.seam_removed += enforce_manifold_keep(
        local.coords.len(),
        &sel.faces,
        &rank,
        &mut alive,
        &keep,
        Crowding::Possible,
    );
    alive
}

/// The tile's record: its new faces that stayed (global indices), their fragments (volumes
/// added for the final outward flips), their vertices, the fragment log and the carried
/// triangles.
fn record(
    local: &Local,
    soup: &TileSoup,
    sel: &Selection,
    alive: &[bool],
    frags: &mut Fragments,
) -> FinalRecord {
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(sel.faces.len() - sel.n_fixed);
    let mut face_frags: Vec<u32> = Vec::with_capacity(sel.faces.len() - sel.n_fixed);
    let mut tags: Vec<u8> = Vec::with_capacity(sel.faces.len() - sel.n_fixed);
    for f in (sel.n_fixed..sel.faces.len()).filter(|&f| alive[f]) {
        tags.push(sel.tags[f]);
        let tri = sel.faces[f];
        frags.add_volume(sel.frags[f], tri.map(|l| local.coords[l as usize]));
        faces.push(tri.map(|l| local.global(l)));
        face_frags.push(sel.frags[f]);
    }
    let carried = carry_lost(
        &soup.own,
        &faces,
        &sel.won,
        &soup.owner,
        &local.verts,
        &local.coords,
    );
    let mut used: Vec<u32> = faces.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    let vertices = used
        .iter()
        .map(|&g| (g, local.coords[local.verts.binary_search(&g).unwrap_or(0)]))
        .collect();
    FinalRecord {
        faces,
        frags: face_frags,
        vertices,
        ops: frags.take_log(),
        carried,
        tags,
    }
}
