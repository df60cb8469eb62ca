//! Tiled meshing: tile plan and ownership, exact KNN in halos, seams (tiled vs in memory),
//! streamed tiles, selection around fixed faces.
//!
//! The model tests use the shipped model; `CIRCMESH_TILING_TEST_MODEL=file.onnx` overrides it
//! (development with another checkpoint).

use circmesh::cloud::{PointCloud, ValidateOptions};
use circmesh::detect::CpuDetector;
use circmesh::knn::{KnnIndex, PatchParams};
use circmesh::mesh::{
    check_faces, select_manifold, select_manifold_free_winding, select_manifold_with_fixed,
    ManifoldOptions, SoupTriangle, TriangleSoup,
};
use circmesh::model::Model;
use circmesh::progress::Progress;
use circmesh::tiling::{plan_halo, target_cells, Grid, MemorySource, TilePlan};
use circmesh::{mesh_cloud, mesh_tiled, MeshOptions, TileOptions};
use std::collections::{HashMap, HashSet};
use std::path::Path;

fn model() -> Model {
    match std::env::var_os("CIRCMESH_TILING_TEST_MODEL") {
        Some(p) => Model::load(Path::new(&p)).expect("test model"),
        None => circmesh::model::shipped::shipped_model().expect("shipped model"),
    }
}

fn kitten() -> PointCloud {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    circmesh::io::read_points(&p).expect("kitten")
}

fn keys(faces: &[[u32; 3]]) -> HashSet<[u32; 3]> {
    faces
        .iter()
        .map(|f| {
            let mut k = *f;
            k.sort_unstable();
            k
        })
        .collect()
}

fn plan_for(cloud: &PointCloud, tile_points: usize) -> (TilePlan, Vec<bool>) {
    let v = cloud.validate(&ValidateOptions::default()).unwrap();
    let grid = Grid::new(&v.bbox, target_cells(cloud.len()));
    let src = MemorySource::new(&grid, &cloud.points, &v.usable);
    (TilePlan::new(grid, &src.counts(), tile_points), v.usable)
}

#[test]
fn tiles_partition_the_points() {
    let cloud = kitten();
    for tp in [500, 2000, 100_000] {
        let (plan, _) = plan_for(&cloud, tp);
        let mut owned = vec![0usize; plan.tiles.len()];
        for p in &cloud.points {
            let t = plan.tile_of(p);
            assert_ne!(t, u32::MAX);
            owned[t as usize] += 1;
        }
        for (t, tb) in plan.tiles.iter().enumerate() {
            assert_eq!(owned[t], tb.points);
            assert!(tb.points <= tp || tb.cells.cells() == 1, "{tb:?}");
        }
        // boxes are disjoint
        for a in 0..plan.tiles.len() {
            for b in a + 1..plan.tiles.len() {
                assert!(!plan.tiles[a].cells.intersects(&plan.tiles[b].cells));
            }
        }
        if tp >= cloud.len() {
            assert_eq!(plan.tiles.len(), 1);
        }
    }
}

#[test]
fn halo_knn_is_exact() {
    let cloud = kitten();
    let (plan, usable) = plan_for(&cloud, 600);
    assert!(plan.tiles.len() >= 6);
    let params = PatchParams { k: 50, eta0: 0.01 };
    let full = KnnIndex::new(&cloud.points, Some(&usable), params).unwrap();
    let mut src = MemorySource::new(&plan.grid, &cloud.points, &usable);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for ti in 0..plan.tiles.len() {
        let (m, _) = plan_halo(&plan, &mut src, ti, params, 1).unwrap();
        let region = plan.tiles[ti].cells.grown(m, plan.grid.dims);
        use circmesh::tiling::TileSource;
        let halo = src.gather(&plan.grid, &region).unwrap();
        let idx = KnnIndex::new(&halo.pts, Some(&halo.usable), params).unwrap();
        for i in 0..halo.len() {
            if plan.tile_of(&halo.pts[i]) as usize != ti {
                continue;
            }
            idx.neighbours_into(i as u32, &mut a);
            full.neighbours_into(halo.idx[i], &mut b);
            let ga: Vec<u32> = a.iter().map(|x| halo.idx[x.1 as usize]).collect();
            let gb: Vec<u32> = b.iter().map(|x| x.1).collect();
            assert_eq!(ga, gb, "tile {ti} point {}", halo.idx[i]);
        }
    }
}

/// A square grid of points with both diagonals of every square in the soup (two conflicting
/// triangulations); the fixed faces triangulate the left half one way.
#[test]
fn selection_respects_fixed_faces() {
    let n = 12u32;
    let mut verts = Vec::new();
    for y in 0..n {
        for x in 0..n {
            verts.push([x as f64, y as f64, 0.0]);
        }
    }
    let id = |x: u32, y: u32| y * n + x;
    let mut tris = Vec::new();
    let mut fixed = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let (a, b, c, d) = (id(x, y), id(x + 1, y), id(x + 1, y + 1), id(x, y + 1));
            for t in [[a, b, c], [a, c, d], [a, b, d], [b, c, d]] {
                let mut k = t;
                k.sort_unstable();
                tris.push(SoupTriangle {
                    key: k,
                    votes: 1 + (x + y) as u8 % 3,
                    confidence: 0.9,
                });
            }
            if x < n / 2 {
                // the other diagonal than the high-vote choice, wound one way
                fixed.push([a, b, d]);
                fixed.push([b, c, d]);
            }
        }
    }
    tris.sort_by_key(|t| t.key);
    tris.dedup_by_key(|t| t.key);
    let soup = TriangleSoup {
        triangles: tris,
        dropped: 0,
    };
    let opts = ManifoldOptions::default();
    let (free, _) = select_manifold(&verts, &soup, &opts);
    assert_eq!(free.len(), 2 * ((n - 1) * (n - 1)) as usize);
    let (new, st) = select_manifold_with_fixed(&verts, &soup, &fixed, &[], &opts);
    assert_eq!(st.fixed_refused, 0);
    let fk = keys(&fixed);
    assert!(new
        .iter()
        .all(|f| !fk.contains(&keys(&[*f]).into_iter().next().unwrap())));
    let mut all = fixed.clone();
    all.extend_from_slice(&new);
    let rep = check_faces(verts.len(), &all);
    assert!(rep.is_manifold(), "{rep:?}");
    assert_eq!(rep.duplicate_faces, 0);
    assert_eq!(rep.inconsistent_edges, 0, "{rep:?}");
    assert_eq!(all.len(), free.len(), "the square is covered");
    assert_eq!(rep.boundary_edges, 4 * (n - 1) as usize);
    // the fixed faces keep their winding: their directed edges are all in the result as given
    let mut dir = HashSet::new();
    for f in &all {
        for i in 0..3 {
            assert!(dir.insert((f[i], f[(i + 1) % 3])));
        }
    }
}

#[test]
fn tiled_matches_in_memory_on_kitten() {
    let cloud = kitten();
    let det = CpuDetector::new(model());
    let opts = MeshOptions::default();
    let hidden = Progress::hidden();
    let (whole, ws) = mesh_cloud(&cloud, &det, &opts, &hidden).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let topts = TileOptions {
        tile_points: 1500,
        stream_dir: Some(dir.path().join("tiles")),
        ..Default::default()
    };
    let (tiled, ts) = mesh_tiled(&cloud, &det, &opts, &topts, &hidden).unwrap();
    assert!(ts.tiling.tiles >= 4, "{:?}", ts.tiling);
    // only faces later tiles can reach are held, and no tile read where some were dropped
    assert_eq!(ts.tiling.fixed_missed, 0, "{:?}", ts.tiling);
    assert!(
        ts.tiling.max_fixed_faces < tiled.faces.len(),
        "{:?}",
        ts.tiling
    );
    assert_eq!(tiled.vertices, cloud.points);
    let (a, b) = (keys(&whole.faces), keys(&tiled.faces));
    let common = a.intersection(&b).count();
    let union = a.union(&b).count().max(1);
    let identical = common as f64 / union as f64;
    eprintln!(
        "kitten: {} vs {} faces, {:.3}% identical; boundary {} vs {}",
        whole.faces.len(),
        tiled.faces.len(),
        100.0 * identical,
        ws.report.boundary_edges,
        ts.mesh.report.boundary_edges
    );
    let rep = check_faces(tiled.vertices.len(), &tiled.faces);
    assert_eq!(rep.non_manifold_edges, 0);
    assert_eq!(rep.non_manifold_vertices, 0);
    assert_eq!(rep.duplicate_faces, 0);
    assert_eq!(rep.degenerate_faces, 0);
    assert_eq!(rep.inconsistent_edges, 0);
    assert!(rep.boundary_edges <= ws.report.boundary_edges, "{rep:?}");
    if !whole.faces.is_empty() {
        assert!(identical >= 0.995, "{:.4}", identical);
    }
    // streamed tiles, merged, are the output mesh (same faces, same windings)
    check_stream(&dir.path().join("tiles"), &tiled);
}

fn check_stream(dir: &Path, mesh: &circmesh::mesh::Mesh) {
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["done"], true);
    let tiles = manifest["tiles"].as_array().unwrap();
    assert_eq!(
        manifest["total_tiles"].as_u64().unwrap() as usize,
        tiles.len()
    );
    // map written (f32) coordinates to vertex ids; duplicates are never face vertices
    let key = |p: &[f64; 3]| p.map(|c| (c as f32).to_bits());
    let mut by_pos: HashMap<[u32; 3], u32> = HashMap::new();
    for (i, p) in mesh.vertices.iter().enumerate() {
        by_pos.entry(key(p)).or_insert(i as u32);
    }
    let mut merged = Vec::new();
    for t in tiles {
        assert_eq!(t["state"], "final");
        let file = dir.join(t["file"].as_str().unwrap());
        let m = circmesh::io::read_mesh(&file).unwrap();
        assert_eq!(m.faces.len() as u64, t["faces"].as_u64().unwrap());
        assert_eq!(m.vertices.len() as u64, t["vertices"].as_u64().unwrap());
        for f in &m.faces {
            merged.push(f.map(|l| by_pos[&key(&m.vertices[l as usize])]));
        }
    }
    assert_eq!(merged.len(), mesh.faces.len());
    let directed = |fs: &[[u32; 3]]| -> HashSet<(u32, u32, u32)> {
        fs.iter()
            .map(|f| {
                // rotate so that the smallest index comes first (winding kept)
                let r = (0..3).min_by_key(|&i| f[i]).unwrap();
                (f[r], f[(r + 1) % 3], f[(r + 2) % 3])
            })
            .collect()
    };
    assert_eq!(directed(&merged), directed(&mesh.faces));
}

/// A white-noise sphere, whose cracks run through several tiles: the seam pass after the
/// sweep (`tiling::seam`) removes and adds faces along them, and its edits reach the output
/// of the in-memory and the out-of-core route alike (same faces, same order) and the streamed
/// tiles (merged, they are the output; the manifest names the tiles it changed).
#[test]
fn seam_pass_edits_reach_every_route_and_the_tiles() {
    use rand::{Rng, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sphere.ply");
    let mut r = rand_pcg::Pcg64::seed_from_u64(21);
    let vertices = (0..4000)
        .map(|_| {
            let z: f64 = r.random_range(-1.0..1.0);
            let phi: f64 = r.random_range(0.0..std::f64::consts::TAU);
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect();
    let sphere = circmesh::mesh::Mesh {
        vertices,
        faces: vec![],
    };
    circmesh::io::write_mesh(&input, &sphere).unwrap();
    let cloud = circmesh::io::read_points(&input).unwrap();
    let det = CpuDetector::new(model());
    let (opts, hidden) = (MeshOptions::default(), Progress::hidden());
    let topts = TileOptions {
        tile_points: 800,
        stream_dir: Some(dir.path().join("tiles")),
        ..Default::default()
    };
    let (mem, ts) = mesh_tiled(&cloud, &det, &opts, &topts, &hidden).unwrap();
    let seam = &ts.tiling.seam;
    assert!(seam.components > 0 && seam.added > 0, "{seam:?}");
    let s = &ts.tiling.sources;
    let total = s.confident + s.second_chance + s.geometric + s.hole_filling;
    assert_eq!(total, mem.faces.len(), "{s:?}");
    assert_eq!(ts.mesh.report.inconsistent_edges, 0);
    assert_eq!(ts.mesh.report.non_manifold_vertices, 0);
    check_stream(&dir.path().join("tiles"), &mem);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("tiles/manifest.json")).unwrap())
            .unwrap();
    let tiles = manifest["tiles"].as_array().unwrap();
    let field = |k: &str| -> u64 { tiles.iter().map(|t| t[k].as_u64().unwrap()).sum() };
    assert_eq!(field("seam_pass_added") as usize, seam.added);
    assert_eq!(field("seam_pass_removed") as usize, seam.removed);
    assert!(tiles
        .iter()
        .any(|t| t["rewritten"] == true && t["seam_pass_added"].as_u64() > Some(0)));
    // out of core: spilled tiles, the pass reading its points back from the spill files
    let out = dir.path().join("out.ply");
    let ftopts = TileOptions {
        spill_above: 0,
        spill_dir: Some(dir.path().to_path_buf()),
        stream_dir: Some(dir.path().join("tiles2")),
        ..topts
    };
    let fs = circmesh::mesh_file_tiled(&input, &out, &det, &opts, &ftopts, &hidden).unwrap();
    assert_eq!(fs.tiling.seam, ts.tiling.seam);
    let m = circmesh::io::read_mesh(&out).unwrap();
    assert_eq!(m.faces, mem.faces);
    check_stream(&dir.path().join("tiles2"), &m);
}

#[test]
fn out_of_core_file_equals_in_memory_tiling() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply");
    let cloud = kitten();
    let det = CpuDetector::new(model());
    let opts = MeshOptions::default();
    let hidden = Progress::hidden();
    let dir = tempfile::tempdir().unwrap();
    let topts = TileOptions {
        tile_points: 1500,
        spill_above: 0,
        spill_dir: Some(dir.path().to_path_buf()),
        stream_dir: Some(dir.path().join("tiles")),
        ..Default::default()
    };
    let (mem, _) = mesh_tiled(&cloud, &det, &opts, &topts, &hidden).unwrap();
    let out = dir.path().join("out.ply");
    let s = circmesh::mesh_file_tiled(&input, &out, &det, &opts, &topts, &hidden).unwrap();
    assert_eq!(s.mesh.points, cloud.len());
    let m = circmesh::io::read_mesh(&out).unwrap();
    assert_eq!(m.vertices.len(), cloud.len());
    for (a, b) in m.vertices.iter().zip(&cloud.points) {
        assert_eq!(a.map(|c| c as f32), b.map(|c| c as f32));
    }
    assert_eq!(m.faces, mem.faces);
    assert_eq!(s.mesh.report.faces, m.faces.len());
    check_stream(&dir.path().join("tiles"), &m);
    check_tiles_share_the_writer(&dir.path().join("tiles"));
    // the streamed output (vertices and their normals from a pass over the input) and the
    // in-memory writer give the same bytes for the same mesh and attributes
    let written = tempfile::tempdir().unwrap();
    let from_memory = written.path().join("mem.ply");
    let (_, normals) = circmesh::io::read_points_with_attributes(&input).unwrap();
    assert_eq!(normals.fields.len(), 3, "kitten.ply's nx, ny, nz");
    let ply = circmesh::io::MeshFormat::Ply;
    circmesh::io::write_mesh_with(&from_memory, &mem, ply, &normals).unwrap();
    assert!(
        std::fs::read(&out).unwrap() == std::fs::read(&from_memory).unwrap(),
        "streamed and in-memory PLY differ"
    );
    // the spill directory is gone; only the output, the tiles and nothing else remain
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut left = left;
    left.sort();
    assert_eq!(left, vec!["out.ply".to_string(), "tiles".to_string()]);
    // OBJ output too
    let obj = dir.path().join("out.obj");
    circmesh::mesh_file_tiled(&input, &obj, &det, &opts, &topts, &hidden).unwrap();
    assert_eq!(circmesh::io::read_mesh(&obj).unwrap().faces, mem.faces);
    let from_memory = written.path().join("mem.obj");
    circmesh::io::write_mesh(&from_memory, &mem).unwrap();
    assert!(
        std::fs::read(&obj).unwrap() == std::fs::read(&from_memory).unwrap(),
        "streamed and in-memory OBJ differ"
    );
}

/// Each tile file is the mesh writer's PLY of the tile's own mesh (its vertices, faces
/// re-indexed to them) plus the `gid` and `fragment` columns: with those columns and their
/// header lines taken out and the comment line of an output put back, its bytes are exactly
/// those `write_mesh` writes for that mesh. A tile writer of its own would drift from this
/// (header order, float or double, record layout).
fn check_tiles_share_the_writer(dir: &Path) {
    let scratch = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let file = entry.unwrap().path();
        if file.extension().is_none_or(|e| e != "ply") {
            continue;
        }
        let tile = circmesh::tiling::read_tile_ply(&file).unwrap();
        let local = |g: u32| tile.vertices.binary_search_by_key(&g, |v| v.0).unwrap() as u32;
        let own_mesh = circmesh::mesh::Mesh {
            vertices: tile.vertices.iter().map(|v| v.1).collect(),
            faces: tile.faces.iter().map(|f| f.map(local)).collect(),
        };
        let plain = scratch.path().join("plain.ply");
        circmesh::io::write_mesh(&plain, &own_mesh).unwrap();
        let bytes = std::fs::read(&file).unwrap();
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = std::str::from_utf8(&bytes[..end]).unwrap();
        let comment = format!("comment circmesh tile {}\n", tile.tile);
        assert!(header.contains(&comment), "{header}");
        let mut rebuilt = header
            .replace(&comment, "comment written by circmesh\n")
            .replace("property uint gid\n", "")
            .replace("property uint fragment\n", "")
            .replace("property uchar source\n", "")
            .into_bytes();
        let vertex_bytes = if header.contains("property double x") {
            24
        } else {
            12
        };
        let (nv, nf) = (tile.vertices.len(), tile.faces.len());
        let body = &bytes[end..];
        for v in 0..nv {
            let at = v * (vertex_bytes + 4);
            rebuilt.extend_from_slice(&body[at..at + vertex_bytes]);
        }
        for f in 0..nf {
            // count and indices, then the fragment (u32) and source (u8) of tile files
            let at = nv * (vertex_bytes + 4) + f * 18;
            rebuilt.extend_from_slice(&body[at..at + 13]);
        }
        assert_eq!(body.len(), nv * (vertex_bytes + 4) + nf * 18);
        assert!(
            rebuilt == std::fs::read(&plain).unwrap(),
            "{}: tile file diverges from the mesh writer",
            file.display()
        );
        checked += 1;
    }
    assert!(checked >= 2, "{checked} tile files");
}

/// Two fixed strips (left and right columns of a grid) wound in opposite directions, as two
/// tiles' fragments that were wound independently; the soup fills the middle. Binding windings
/// must leave a crack; free windings (different groups) cover the square, and the labels and
/// flips say how to make it consistent. Within one group the windings bind again.
#[test]
fn free_winding_joins_fragments_wound_apart() {
    let n = 10u32;
    let verts: Vec<[f64; 3]> = (0..n * n)
        .map(|i| [(i % n) as f64, (i / n) as f64, 0.0])
        .collect();
    let id = |x: u32, y: u32| y * n + x;
    let (mut tris, mut fixed, mut group) = (Vec::new(), Vec::new(), Vec::new());
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let (a, b, c, d) = (id(x, y), id(x + 1, y), id(x + 1, y + 1), id(x, y + 1));
            if x < 2 {
                fixed.extend([[a, b, c], [a, c, d]]); // counter-clockwise
                group.extend([0, 0]);
            } else if x >= n - 3 {
                fixed.extend([[a, c, b], [a, d, c]]); // clockwise
                group.extend([1, 1]);
            } else {
                for k in [[a, b, c], [a, c, d]] {
                    let mut k = k;
                    k.sort_unstable();
                    tris.push(SoupTriangle {
                        key: k,
                        votes: 2,
                        confidence: 0.9,
                    });
                }
            }
        }
    }
    tris.sort_by_key(|t| t.key);
    let soup = TriangleSoup {
        triangles: tris,
        dropped: 0,
    };
    let opts = ManifoldOptions::default();
    let total = 2 * ((n - 1) * (n - 1)) as usize;
    let (bound, _) = select_manifold_with_fixed(&verts, &soup, &fixed, &[], &opts);
    assert!(
        fixed.len() + bound.len() < total,
        "binding windings leave a crack"
    );
    let (sel, st) = select_manifold_free_winding(&verts, &soup, &fixed, &group, &[], &opts);
    assert_eq!(st.fixed_refused, 0);
    assert_eq!(sel.faces.len(), total, "the square is covered");
    let label = sel.faces[0].label;
    assert!(sel.faces.iter().all(|f| f.label == label), "one component");
    let all: Vec<[u32; 3]> = sel.faces.iter().map(|f| f.tri).collect();
    let rep = check_faces(verts.len(), &all);
    assert!(rep.is_manifold() && rep.inconsistent_edges == 0, "{rep:?}");
    // exactly one of the two strips comes back flipped, all of its faces
    let flipped: HashSet<u32> = sel
        .faces
        .iter()
        .filter(|f| f.flipped)
        .map(|f| group[f.fixed.unwrap() as usize])
        .collect();
    assert_eq!(flipped.len(), 1);
    let g = *flipped.iter().next().unwrap();
    let n_flipped = sel.faces.iter().filter(|f| f.flipped).count();
    assert_eq!(n_flipped, group.iter().filter(|&&x| x == g).count());
    // one group for both strips: the windings bind, the crack comes back
    let same = vec![0u32; fixed.len()];
    let (sel1, _) = select_manifold_free_winding(&verts, &soup, &fixed, &same, &[], &opts);
    assert!(sel1.faces.len() < total);
}
