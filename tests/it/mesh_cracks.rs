//! Meshes without cracks (issue 12): what the detector left open is finished by second-chance
//! candidates and geometric proposals, cracks of any length are closed, openings keep their
//! borders, and the mesh stays edge- and vertex-manifold throughout.

use crate::common::mesh::*;
use circmesh::cloud::PointCloud;
use circmesh::detect::CpuDetector;
use circmesh::mesh::{
    assemble, boundary_loops, check_mesh, AssembleOptions, CompleteOptions, Mesh,
};
use circmesh::progress::Progress;
use circmesh::{mesh_cloud, MeshOptions};
use rand::Rng;
use std::f64::consts::{PI, TAU};

fn assert_manifold(name: &str, mesh: &Mesh) -> circmesh::mesh::MeshReport {
    let rep = check_mesh(mesh);
    assert_eq!(rep.non_manifold_edges, 0, "{name}: {rep:?}");
    assert_eq!(rep.non_manifold_vertices, 0, "{name}: {rep:?}");
    assert_eq!(rep.degenerate_faces, 0, "{name}: {rep:?}");
    assert_eq!(rep.duplicate_faces, 0, "{name}: {rep:?}");
    assert_eq!(rep.inconsistent_edges, 0, "{name}: {rep:?}");
    rep
}

fn without_completion() -> AssembleOptions {
    AssembleOptions {
        complete: CompleteOptions {
            proposals: false,
            close_cracks: false,
            close_shadows: false,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// A torus grid whose faces across two full rings of columns are missing: two cracks, each
/// one or two spacings wide and as long as the torus is round (far longer than `max_hole`).
#[test]
fn long_cracks_of_a_torus_are_closed() {
    let t = torus(60, 24, 3);
    let nv = 24;
    let cracked: Vec<[u32; 3]> = t
        .faces
        .iter()
        .enumerate()
        .filter(|(f, _)| {
            let column = f / (2 * nv);
            column != 10 && column != 40 && column != 41
        })
        .map(|(_, t)| *t)
        .collect();
    let mut r = rng(8);
    let cands = candidates_from_faces(&cracked, &mut r, (0.85, 1.0));
    let (before, _) = assemble(&t.vertices, &cands, &without_completion());
    let rb = assert_manifold("before", &before);
    assert!(rb.boundary_edges >= 4 * 24, "{rb:?}");
    let (after, stats) = assemble(&t.vertices, &cands, &AssembleOptions::default());
    let ra = assert_manifold("after", &after);
    eprintln!(
        "torus cracks: boundary edges {} -> {}; {}",
        rb.boundary_edges, ra.boundary_edges, stats.sources
    );
    assert_eq!(ra.boundary_edges, 0, "{ra:?} {:?}", stats.complete);
    assert!(stats.sources.geometric > 0);
    assert_eq!(ra.faces, t.faces.len());
}

/// A square grid with a round hole of radius 6 spacings, and the grid's outer border: both are
/// openings and stay open however many proposals are made; nothing is bridged over the hole.
#[test]
fn openings_keep_their_borders() {
    let n = 40usize;
    let mut r = rng(4);
    let mut vertices = Vec::new();
    let mut index = vec![u32::MAX; n * n];
    let (cx, cy, rad) = (20.0, 20.0, 6.0);
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f64, j as f64);
            if (x - cx).hypot(y - cy) < rad {
                continue;
            }
            index[i * n + j] = vertices.len() as u32;
            vertices.push([
                x + r.random_range(-0.1..0.1),
                y + r.random_range(-0.1..0.1),
                0.0,
            ]);
        }
    }
    let mut faces = Vec::new();
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let q = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)].map(|(a, b)| index[a * n + b]);
            if q.contains(&u32::MAX) {
                continue;
            }
            faces.push([q[0], q[1], q[2]]);
            faces.push([q[0], q[2], q[3]]);
        }
    }
    let truth = check_mesh(&Mesh {
        vertices: vertices.clone(),
        faces: faces.clone(),
    });
    // the detector misses a few faces here and there
    let kept: Vec<[u32; 3]> = faces
        .iter()
        .copied()
        .filter(|_| r.random_bool(0.9))
        .collect();
    let cands = candidates_from_faces(&kept, &mut r, (0.85, 1.0));
    let (mesh, stats) = assemble(&vertices, &cands, &AssembleOptions::default());
    let rep = assert_manifold("grid", &mesh);
    eprintln!(
        "open grid: {} boundary edges (truth {}); {}; {:?}",
        rep.boundary_edges, truth.boundary_edges, stats.sources, stats.complete
    );
    // the two borders are still there (a proposal may cut off a border vertex whose faces
    // were missed), the holes the detector left inside are closed
    let loops = boundary_loops(vertices.len(), &mesh.faces);
    assert_eq!(loops.len(), 2, "{loops:?}");
    assert!(stats.complete.long_loops == 2 && stats.complete.crack_loops == 0);
    assert!(rep.boundary_edges <= truth.boundary_edges, "{rep:?}");
    assert!(
        rep.boundary_edges * 100 >= truth.boundary_edges * 90,
        "{rep:?}"
    );
    assert!(
        rep.faces * 100 >= faces.len() * 99,
        "{} of {}",
        rep.faces,
        faces.len()
    );
    // no face over the hole
    for t in &mesh.faces {
        let c = t.iter().fold([0.0; 2], |a, &v| {
            let p = vertices[v as usize];
            [a[0] + p[0] / 3.0, a[1] + p[1] / 3.0]
        });
        assert!(
            (c[0] - cx).hypot(c[1] - cy) > rad - 1.0,
            "face {t:?} over the hole"
        );
    }
}

/// The same rules hold for second-chance and proposed faces on random, conflicting soups over
/// surfaces with holes: 0 non-manifold edges and vertices, consistent windings.
#[test]
fn new_candidates_stay_manifold_on_holed_tori() {
    for seed in 0..40u64 {
        let mut r = rng(9000 + seed);
        let t = torus(r.random_range(8..40), r.random_range(6..20), seed);
        // holes: faces around a few random vertices dropped
        let mut faces = t.faces.clone();
        for _ in 0..r.random_range(1..6) {
            let v = r.random_range(0..t.vertices.len()) as u32;
            let around: Vec<u32> = faces
                .iter()
                .filter(|f| f.contains(&v))
                .flat_map(|f| f.iter().copied())
                .collect();
            faces.retain(|f| !f.iter().any(|w| around.contains(w)));
        }
        let mut cands = candidates_from_faces(&faces, &mut r, (0.0, 1.0));
        cands.retain(|_| r.random_bool(0.8));
        let n_noise = r.random_range(0..t.faces.len());
        cands.extend(noise_candidates(
            t.vertices.len(),
            &t.faces,
            n_noise,
            &mut r,
            (0.0, 0.9),
        ));
        let mut opts = AssembleOptions {
            max_hole: [0, 6, 20][seed as usize % 3],
            confident_threshold: Some(0.5),
            ..Default::default()
        };
        if seed % 2 == 1 {
            opts.complete.proposal.max_radius = 5.0;
            opts.complete.proposal.min_quality = 0.0;
            opts.complete.proposal.max_tilt_deg = 90.0;
        }
        let (mesh, stats) = assemble(&t.vertices, &cands, &opts);
        let name = format!("holed torus {seed}");
        assert_manifold(&name, &mesh);
        assert_eq!(stats.safety_removed, 0, "{name}: {stats:?}");
        assert_eq!(stats.orient.non_orientable, 0, "{name}");
    }
}

fn sphere_white_noise(n: usize, seed: u64) -> PointCloud {
    let mut r = rng(seed);
    let points = (0..n)
        .map(|_| {
            let z: f64 = r.random_range(-1.0..1.0);
            let phi: f64 = r.random_range(0.0..TAU);
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect();
    PointCloud { points }
}

fn v1_options(complete: bool) -> MeshOptions {
    // every point detected, as the v1 runs these tests were written on
    let mut o = MeshOptions {
        detect: circmesh::pipeline::DetectScope::All,
        ..MeshOptions::default()
    };
    if !complete {
        o.second_chance = None;
        o.assemble = without_completion();
    }
    o
}

/// A sphere sampled by white noise (uniform random points): the first model (v1) leaves holes
/// and cracks; finishing the surface leaves far fewer boundary edges.
#[test]
fn white_noise_sphere_ends_with_far_fewer_boundary_edges() {
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let cloud = sphere_white_noise(4000, 21);
    let hidden = Progress::hidden();
    let (m0, s0) = mesh_cloud(&cloud, &det, &v1_options(false), &hidden).unwrap();
    let (m1, s1) = mesh_cloud(&cloud, &det, &v1_options(true), &hidden).unwrap();
    let r0 = assert_manifold("v1", &m0);
    let r1 = assert_manifold("finished", &m1);
    eprintln!(
        "white-noise sphere: boundary edges {} -> {}, faces {} -> {}",
        r0.boundary_edges, r1.boundary_edges, r0.faces, r1.faces
    );
    assert_eq!(s0.report, r0);
    assert_eq!(s1.report, r1);
    assert!(r0.boundary_edges > 100, "{r0:?}");
    assert!(
        r1.boundary_edges * 4 <= r0.boundary_edges,
        "{} -> {}",
        r0.boundary_edges,
        r1.boundary_edges
    );
    // a sphere: Euler characteristic 2 when closed; at least far closer to it
    assert!(r1.faces > r0.faces);
}

/// A spherical cap (an open surface, 120 degrees wide) sampled by white noise keeps its rim:
/// one long boundary loop remains, near the rim, and no face leaves the cap.
#[test]
fn open_cap_keeps_its_rim() {
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let mut r = rng(33);
    let zmin = (PI / 3.0).cos();
    let points: Vec<[f64; 3]> = (0..3000)
        .map(|_| {
            let z: f64 = r.random_range(zmin..1.0);
            let phi: f64 = r.random_range(0.0..TAU);
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect();
    let cloud = PointCloud {
        points: points.clone(),
    };
    let (m, _) = mesh_cloud(&cloud, &det, &v1_options(true), &Progress::hidden()).unwrap();
    assert_manifold("cap", &m);
    let loops = boundary_loops(m.vertices.len(), &m.faces);
    let rim_len = TAU * (1.0 - zmin * zmin).sqrt();
    let longest = loops
        .iter()
        .max_by_key(|l| l.len())
        .expect("the rim is a boundary loop");
    // the longest loop runs along the rim, all around it
    let near_rim = longest
        .iter()
        .filter(|&&v| points[v as usize][2] < zmin + 0.08)
        .count();
    assert!(
        near_rim * 10 >= longest.len() * 8,
        "{near_rim} of {}",
        longest.len()
    );
    // nothing bridges the rim: every face lies on the sphere (a lid would cut inside it)
    for t in &m.faces {
        let c = t.iter().fold([0.0; 3], |a, &v| {
            let p = points[v as usize];
            [a[0] + p[0] / 3.0, a[1] + p[1] / 3.0, a[2] + p[2] / 3.0]
        });
        let r = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        assert!(r > 0.97, "face {t:?} off the cap (centroid radius {r})");
    }
    let mut length = 0.0;
    for i in 0..longest.len() {
        let (a, b) = (
            points[longest[i] as usize],
            points[longest[(i + 1) % longest.len()] as usize],
        );
        length += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    }
    assert!(length >= rim_len * 0.9, "rim loop {length} of {rim_len}");
}

/// Faces of a mesh of a sphere about the origin wound against the majority: a consistently
/// wound sphere faces one way (outwards or inwards) all over, bar folded flaps.
fn misoriented(mesh: &Mesh) -> usize {
    let outward = mesh
        .faces
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(|v| glam::DVec3::from(mesh.vertices[v as usize]));
            (b - a).cross(c - a).dot(a + b + c) > 0.0
        })
        .count();
    outward.min(mesh.faces.len() - outward)
}

/// Issue 12's seam bar: the tiled mesh has at most 0.1 % of the edges more boundary edges
/// than the in-memory one.
fn assert_seams_within_bar(
    label: &str,
    tiled: &circmesh::mesh::MeshReport,
    whole: &circmesh::mesh::MeshReport,
) {
    let margin = (whole.edges / 1000).max(1);
    assert!(
        tiled.boundary_edges <= whole.boundary_edges + margin,
        "{label}: tiled {} vs in memory {} (+{margin} allowed)",
        tiled.boundary_edges,
        whole.boundary_edges
    );
}

fn tiled_sphere(opts: &MeshOptions) -> (circmesh::mesh::MeshReport, usize) {
    let (rep, ts) = tiled_sphere_of(opts, 4000, 800);
    (rep, ts.tiling.tiles)
}

/// The white-noise sphere of `n` points meshed in tiles of `tile_points`, checked: manifold,
/// consistently wound, no winding conflict, each face once, sources adding up.
fn tiled_sphere_of(
    opts: &MeshOptions,
    n: usize,
    tile_points: usize,
) -> (circmesh::mesh::MeshReport, circmesh::TiledSummary) {
    let (_, rt, ts) = tiled_sphere_mesh(opts, n, tile_points);
    (rt, ts)
}

/// The v1 model decoding as the contract's first rule did: the two rows that best fit
/// the predicted sphere, with no emptiness test. Its triangles disagree more between
/// neighbouring points, which leaves the cracks that the erosion rounds exist for.
fn first_rule_detector() -> CpuDetector {
    let mut model = crate::common::detect::hole_leaving_model();
    model.config.decode.candidates = 2;
    model.config.decode.centre_tol = 1e3;
    model.config.decode.empty_margin = 0.999;
    CpuDetector::new(model)
}

/// [`tiled_sphere_of`] with the mesh.
fn tiled_sphere_mesh(
    opts: &MeshOptions,
    n: usize,
    tile_points: usize,
) -> (Mesh, circmesh::mesh::MeshReport, circmesh::TiledSummary) {
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    tiled_sphere_mesh_by(&det, opts, n, tile_points)
}

/// [`tiled_sphere_mesh`] with another detector.
fn tiled_sphere_mesh_by(
    det: &CpuDetector,
    opts: &MeshOptions,
    n: usize,
    tile_points: usize,
) -> (Mesh, circmesh::mesh::MeshReport, circmesh::TiledSummary) {
    use circmesh::{mesh_tiled, TileOptions};
    let cloud = sphere_white_noise(n, 21);
    let dir = tempfile::tempdir().unwrap();
    let topts = TileOptions {
        tile_points,
        stream_dir: Some(dir.path().join("tiles")),
        ..Default::default()
    };
    let (tiled, ts) = mesh_tiled(&cloud, det, opts, &topts, &Progress::hidden()).unwrap();
    assert!(ts.tiling.tiles >= 4, "{:?}", ts.tiling);
    let rt = assert_manifold("tiled", &tiled);
    assert_eq!(ts.mesh.report, rt);
    // windings tied across tiles are never contradicted (that is what leaves inconsistent
    // edges after the final flips)
    assert_eq!(ts.tiling.winding_conflicts, 0, "{:?}", ts.tiling);
    assert_eq!(ts.tiling.fixed_missed, 0, "{:?}", ts.tiling);
    let s = &ts.tiling.sources;
    assert_eq!(
        s.confident + s.second_chance + s.geometric + s.hole_filling,
        rt.faces,
        "{s:?}"
    );
    // each face once
    let mut keys: Vec<[u32; 3]> = tiled
        .faces
        .iter()
        .map(|f| {
            let mut k = *f;
            k.sort_unstable();
            k
        })
        .collect();
    keys.sort_unstable();
    let nk = keys.len();
    keys.dedup();
    assert_eq!(keys.len(), nk);
    (tiled, rt, ts)
}

/// Tiles erode cracks as the in-memory assembly does: around the cracks a tile measures, its
/// own new faces are removed and the region meshed again. A triangle removed and meshed
/// again winds with its new neighbours, so windings tied across tiles are never contradicted
/// (`tiled_sphere_of` asserts no conflict and no inconsistent edge: this sphere in eight
/// tiles left 8 inconsistent edges when such a triangle kept its old winding). The v1
/// decoding and the vote on joins through folds leave this sphere no crack worth eroding, so
/// the detector decodes as the first rule did and the selection joins components at once.
#[test]
fn tiles_erode_cracks_and_keep_windings() {
    let mut opts = v1_options(true);
    opts.assemble.defer_dihedral_deg = 0.0;
    let (_, rep, ts) = tiled_sphere_mesh_by(&first_rule_detector(), &opts, 8_000, 1000);
    let c = &ts.tiling.complete;
    eprintln!(
        "white-noise sphere 8k, {} tiles: eroded {}, boundary edges {}",
        ts.tiling.tiles, c.eroded_faces, rep.boundary_edges
    );
    assert!(ts.tiling.tiles >= 4, "{:?}", ts.tiling);
    assert!(c.eroded_faces > 0, "{c:?}");
}

/// Tiled runs run the completion stages too (issue 12, "Seams"): the white-noise sphere meshed
/// in tiles ends with far fewer boundary edges than the tiled v1 assembly (what tiled runs
/// gave before: the stages did not run there), manifold, each face once.
#[test]
fn tiled_white_noise_sphere_is_finished() {
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let cloud = sphere_white_noise(4000, 21);
    let (whole, _) = mesh_cloud(&cloud, &det, &v1_options(true), &Progress::hidden()).unwrap();
    let rw = assert_manifold("in memory", &whole);
    let (r0, tiles) = tiled_sphere(&v1_options(false));
    let (r1, _) = tiled_sphere(&v1_options(true));
    eprintln!(
        "white-noise sphere, {tiles} tiles: boundary edges in memory {}, tiled v1 {}, tiled \
         finished {}",
        rw.boundary_edges, r0.boundary_edges, r1.boundary_edges
    );
    assert!(
        r1.boundary_edges * 2 <= r0.boundary_edges,
        "{} -> {}",
        r0.boundary_edges,
        r1.boundary_edges
    );
    assert!(r1.faces > r0.faces);
}

/// The target of issue 12 for seams: a tiled mesh has no more boundary edges than the
/// in-memory mesh, +0.1 % of the edges. The extra boundary of the tiles lay on crack loops
/// that run through several tiles, which no tile sees whole (see bench/results/cracks.md,
/// "Where the tiled boundary lies"); the seam pass after the sweep (`tiling::seam`) finishes
/// them.
#[test]
fn tiled_white_noise_sphere_matches_in_memory() {
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let cloud = sphere_white_noise(4000, 21);
    let opts = v1_options(true);
    let (whole, _) = mesh_cloud(&cloud, &det, &opts, &Progress::hidden()).unwrap();
    let rw = assert_manifold("in memory", &whole);
    let (tiled, rt, ts) = tiled_sphere_mesh(&opts, 4000, 800);
    // wound one way all over, as in memory, but for folded flaps
    let (wrong, wrong_whole) = (misoriented(&tiled), misoriented(&whole));
    assert!(
        wrong <= wrong_whole + rt.faces / 100,
        "{wrong} of {} faces wound the other way (in memory {wrong_whole})",
        rt.faces
    );
    let before = ts.tiling.seam.boundary_before;
    eprintln!(
        "white-noise sphere, {} tiles: boundary edges in memory {}, tiled {before} after the \
         sweep, {} after the seam pass",
        ts.tiling.tiles, rw.boundary_edges, rt.boundary_edges
    );
    assert!(rt.boundary_edges < before, "{:?}", ts.tiling.seam);
    assert_seams_within_bar("white-noise sphere", &rt, &rw);
}

/// Issue 12, seams, where the tiles twisted the windings: the white-noise spheres of 8,000
/// points in 1,000-point tiles and of 12,000 in 2,400-point tiles. With the in-memory fold
/// limit (20 degrees) in the tiles' selection, faces folded onto their neighbours tied
/// fragments the wrong way round: whole regions came out wound inwards (2,602 of 15,657 and
/// 3,562 of 23,549 faces, in memory 33 and 51) and the cracks between the two windings could
/// not be closed (663 boundary edges, in memory 489). See bench/results/cracks.md, "Windings
/// of the sweep".
#[test]
fn tiled_white_noise_spheres_are_wound_one_way_and_match_in_memory() {
    let det = CpuDetector::new(crate::common::detect::hole_leaving_model());
    let opts = v1_options(true);
    for (n, tile_points) in [(8000, 1000), (12_000, 2400)] {
        let cloud = sphere_white_noise(n, 21);
        let (whole, _) = mesh_cloud(&cloud, &det, &opts, &Progress::hidden()).unwrap();
        let rw = assert_manifold("in memory", &whole);
        let (tiled, rt, ts) = tiled_sphere_mesh(&opts, n, tile_points);
        let (wrong, wrong_whole) = (misoriented(&tiled), misoriented(&whole));
        eprintln!(
            "white-noise sphere {n}, {} tiles: boundary edges in memory {}, tiled {}; wound \
             the other way: in memory {wrong_whole}, tiled {wrong}",
            ts.tiling.tiles, rw.boundary_edges, rt.boundary_edges
        );
        assert!(
            wrong <= wrong_whole + rt.faces / 100,
            "{n}: {wrong} of {} faces wound the other way (in memory {wrong_whole})",
            rt.faces
        );
        assert_seams_within_bar(&format!("{n}"), &rt, &rw);
    }
}
