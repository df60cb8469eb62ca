//! `circmesh eval` metrics: exact cases, known translations, topology checks, scale invariance,
//! and agreement with an independent scipy computation on a real mesh (fandisk).

use circmesh::io::read_mesh;
use circmesh::mesh::{check_mesh, Mesh};
use circmesh::metrics::{
    compare_samples, evaluate, mesh_checks, sample_pair, write_samples_npy, EvalOptions,
    MetricsError, Samples,
};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

fn cube(s: f64) -> Mesh {
    let vertices = (0..8)
        .map(|i| {
            [
                (i & 1) as f64 * s,
                ((i >> 1) & 1) as f64 * s,
                ((i >> 2) & 1) as f64 * s,
            ]
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Mesh { vertices, faces }
}

fn plate(s: f64, dz: f64) -> Mesh {
    Mesh {
        vertices: vec![
            [0.0, 0.0, dz],
            [s, 0.0, dz],
            [s, s, dz],
            [0.0, s, dz],
            [9.0 * s, 9.0 * s, 9.0 * s],
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
    }
}

fn small() -> EvalOptions {
    EvalOptions {
        samples: 20_000,
        ..Default::default()
    }
}

#[test]
fn mesh_against_itself() {
    let r = evaluate(&cube(1.0), &cube(1.0), &small()).unwrap();
    let s = &r.surface;
    assert_eq!((s.cd1, s.cd2, s.f1, s.nc), (0.0, 0.0, 1.0, 1.0));
    assert!(s.nr.abs() < 1e-6);
    assert!(s.edge_samples_pred > 100 && s.edge_samples_pred == s.edge_samples_ref);
    assert_eq!((s.ecd1, s.ef1), (Some(0.0), Some(1.0)));
    assert!(r.notes.is_empty());
    // Independent samplings of the same surface: small but non-zero distances.
    let opts = small();
    let (a, _) = sample_pair(&cube(1.0), &cube(1.0), &opts).unwrap();
    let (b, _) = sample_pair(&cube(1.0), &cube(1.0), &EvalOptions { seed: 7, ..opts }).unwrap();
    let m = compare_samples(&a, &b);
    // 20k samples on area 2 (cube, diagonal 1) are ~0.01 apart.
    assert!(m.cd1 > 0.0 && m.cd1 < 1.5, "cd1 {}", m.cd1);
    assert!(m.nc > 0.98, "{m:?}");
}

#[test]
fn translated_plate_gives_the_offset() {
    for s in [1.0, 1e30, 1e-30] {
        let r = evaluate(&plate(s, 0.05 * s), &plate(s, 0.0), &small()).unwrap();
        // The reference diagonal is √2·s (the unused far vertex does not count).
        let d = 0.05 / 2f64.sqrt();
        let m = &r.surface;
        assert!(
            (m.cd1 - 2.0 * d * 100.0).abs() < 1e-9,
            "scale {s}: cd1 {}",
            m.cd1
        );
        assert!((m.cd2 - 2.0 * d * d * 1e5).abs() < 1e-6, "cd2 {}", m.cd2);
        assert_eq!((m.f1, m.nc), (0.0, 1.0));
        assert_eq!((m.ecd1, m.ef1, m.edge_samples_pred), (None, None, 0));
        assert_eq!(r.notes.len(), 2, "{:?}", r.notes);
        let json = serde_json::to_value(&r).unwrap();
        assert!(json["ecd1"].is_null() && json["cd1"].is_f64() && json["mesh"]["edges"] == 5);
        assert!(r.to_string().contains("ECD1 (x100)             n/a"), "{r}");
    }
    // A small offset within the F-score threshold: everything matches.
    let r = evaluate(&plate(1.0, 0.002), &plate(1.0, 0.0), &small()).unwrap();
    assert_eq!(r.surface.f1, 1.0);
}

#[test]
fn topology_checks() {
    let c = mesh_checks(&cube(1.0));
    assert_eq!(
        (
            c.edges,
            c.boundary_edges,
            c.non_manifold_edges,
            c.non_manifold_vertices
        ),
        (18, 0, 0, 0)
    );
    assert_eq!(c.vertices_used_pct, 100.0);
    let p = mesh_checks(&plate(1.0, 0.0));
    assert_eq!((p.edges, p.boundary_edges, p.vertices_used), (5, 4, 4));
    assert_eq!((p.boundary_edges_pct, p.vertices_used_pct), (80.0, 80.0));
    // Three faces on one edge (both its ends are non-manifold); a second fan at vertex 0;
    // junk faces are set aside.
    let m = Mesh {
        vertices: vec![[0.0; 3]; 7],
        faces: vec![
            [0, 1, 2],
            [0, 1, 3],
            [0, 1, 4],
            [0, 5, 6],
            [1, 1, 2],
            [0, 1, 99],
        ],
    };
    let c = mesh_checks(&m);
    assert_eq!(
        (
            c.non_manifold_edges,
            c.non_manifold_vertices,
            c.invalid_faces
        ),
        (1, 2, 2)
    );
}

/// Three triangles on edge 0–1 are edge-connected at both ends, but no single fan: `eval`
/// once counted 0 non-manifold vertices here while assembly's check counted 2.
#[test]
fn non_manifold_edge_ends_are_non_manifold_vertices() {
    let book = Mesh {
        vertices: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0],
            [0.5, -1.0, 0.0],
            [0.5, 0.0, 1.0],
        ],
        faces: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    };
    let c = mesh_checks(&book);
    assert_eq!((c.non_manifold_edges, c.non_manifold_vertices), (1, 2));
    assert_eq!(
        c.non_manifold_vertices,
        check_mesh(&book).non_manifold_vertices
    );
}

/// `eval` and assembly count with one check: every count agrees on random soups full of
/// pinches, non-manifold edges, duplicates and invalid faces.
#[test]
fn eval_checks_match_mesh_checks_on_random_soups() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
    for _ in 0..200 {
        let nv = rng.random_range(3..12u32);
        let faces = (0..rng.random_range(0..30))
            .map(|_| std::array::from_fn(|_| rng.random_range(0..nv + 1)))
            .collect();
        let mesh = Mesh {
            vertices: vec![[0.0; 3]; nv as usize],
            faces,
        };
        let (c, r) = (mesh_checks(&mesh), check_mesh(&mesh));
        assert_eq!(
            (c.faces, c.invalid_faces, c.edges, c.boundary_edges),
            (r.faces, r.degenerate_faces, r.edges, r.boundary_edges),
            "{mesh:?}"
        );
        assert_eq!(
            (c.non_manifold_edges, c.non_manifold_vertices),
            (r.non_manifold_edges, r.non_manifold_vertices),
            "{mesh:?}"
        );
        assert_eq!(c.vertices_used, r.vertices - r.unused_vertices, "{mesh:?}");
    }
}

#[test]
fn errors() {
    let empty = Mesh {
        vertices: vec![[0.0; 3]; 3],
        faces: vec![],
    };
    assert_eq!(
        evaluate(&cube(1.0), &empty, &small()),
        Err(MetricsError::NoArea { which: "reference" })
    );
    assert_eq!(
        evaluate(&empty, &cube(1.0), &small()),
        Err(MetricsError::NoArea { which: "evaluated" })
    );
    let flat = Mesh {
        vertices: vec![[1.0; 3]; 3],
        faces: vec![[0, 1, 2]],
    };
    assert!(matches!(
        evaluate(&cube(1.0), &flat, &small()),
        Err(MetricsError::DegenerateReference { .. })
    ));
    let bad = Mesh {
        vertices: vec![[0.0; 3]; 3],
        faces: vec![[0, 1, 5]],
    };
    assert!(matches!(
        evaluate(&bad, &cube(1.0), &small()),
        Err(MetricsError::BadIndex { .. })
    ));
    let zero = EvalOptions {
        samples: 0,
        ..Default::default()
    };
    assert_eq!(
        evaluate(&cube(1.0), &cube(1.0), &zero),
        Err(MetricsError::SampleCount)
    );
}

/// fandisk from the CGAL data set, extracted into a temporary directory when not at /tmp/cgal.
fn fandisk(tmp: &Path) -> Option<PathBuf> {
    let known = PathBuf::from("/tmp/cgal/data/meshes/fandisk.off");
    if known.exists() {
        return Some(known);
    }
    let status = std::process::Command::new("tar")
        .args(["-xzf", "/usr/share/doc/libcgal-dev/data.tar.gz", "-C"])
        .arg(tmp)
        .arg("data/meshes/fandisk.off")
        .status()
        .ok()?;
    let path = tmp.join("data/meshes/fandisk.off");
    (status.success() && path.exists()).then_some(path)
}

/// Noisy vertices (±0.3 % of the bbox diagonal) and every 25th face removed.
fn perturbed(mesh: &Mesh) -> Mesh {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let amp = 0.003
        * circmesh::cloud::Bbox::of(&mesh.vertices)
            .unwrap()
            .diagonal();
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| p.map(|c| c + amp * (rng.random::<f64>() * 2.0 - 1.0)))
        .collect();
    let faces = mesh
        .faces
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 25 != 7)
        .map(|(_, f)| *f)
        .collect();
    Mesh { vertices, faces }
}

fn python() -> Option<PathBuf> {
    let p = PathBuf::from(std::env::var_os("HOME")?).join(".cache/circmesh-venv/bin/python");
    p.exists().then_some(p)
}

#[test]
fn fandisk_matches_independent_scipy_computation() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(path) = fandisk(tmp.path()) else {
        println!("skipped: fandisk.off not found and the CGAL data archive is absent");
        return;
    };
    let reference = read_mesh(&path).unwrap();
    assert_eq!(
        (reference.vertices.len(), reference.faces.len()),
        (6475, 12946)
    );
    let pred = perturbed(&reference);
    let opts = EvalOptions::default();
    let (ps, rs) = sample_pair(&pred, &reference, &opts).unwrap();
    let t = std::time::Instant::now();
    let report = circmesh::metrics::report_from_samples(&pred, &ps, &rs, &opts);
    println!("{report}\n(metrics in {:.2} s)", t.elapsed().as_secs_f64());
    let m = &report.surface;
    assert!(
        m.cd1 > 0.05 && m.f1 < 0.999 && m.nc < 0.999,
        "a non-trivial comparison: {m:?}"
    );
    assert!(m.edge_samples_pred > 1000 && m.edge_samples_ref > 1000);
    assert!(report.mesh.boundary_edges > 0 && report.mesh.non_manifold_edges == 0);

    let Some(py) = python() else {
        println!("skipped cross-check: ~/.cache/circmesh-venv/bin/python is absent");
        return;
    };
    let (pf, rf) = (tmp.path().join("pred.npy"), tmp.path().join("ref.npy"));
    write_samples_npy(&pf, &ps).unwrap();
    write_samples_npy(&rf, &rs).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/metrics_crosscheck.py");
    let out = std::process::Command::new(py)
        .arg(script)
        .arg(&pf)
        .arg(&rf)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rust = serde_json::to_value(m).unwrap();
    for key in [
        "cd1",
        "cd2",
        "f1",
        "precision",
        "recall",
        "nc",
        "nr",
        "ecd1",
        "ef1",
        "edge_samples_pred",
        "edge_samples_ref",
    ] {
        let (a, b) = (rust[key].as_f64().unwrap(), py[key].as_f64().unwrap());
        let rel = (a - b).abs() / b.abs().max(1e-12);
        println!("{key:<18} rust {a:<14.6} python {b:<14.6} rel {rel:.2e}");
        assert!(rel < 0.01, "{key}: rust {a} vs python {b}");
    }
}

#[test]
fn npy_dump_is_well_formed() {
    let s = Samples {
        points: vec![[1.0, 2.0, 3.0]; 5],
        normals: vec![[0.0, 0.0, 1.0]; 5],
    };
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("s.npy");
    write_samples_npy(&p, &s).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + header_len) % 64, 0);
    assert_eq!(bytes.len(), 10 + header_len + 5 * 6 * 8);
    assert!(std::str::from_utf8(&bytes[10..10 + header_len])
        .unwrap()
        .contains("(5, 6)"));
}
