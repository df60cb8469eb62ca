//! Shared helpers for the mesh tests: a small OFF reader, the CGAL data location, generators.
#![allow(dead_code)]

use circmesh::mesh::Candidate;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub struct OffMesh {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
}

/// Minimal OFF reader: comments (#), OFF/COFF/NOFF headers, polygons fan-triangulated.
pub fn read_off(path: &Path) -> Option<OffMesh> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut toks = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .flat_map(|l| l.split_whitespace());
    let head = toks.next()?;
    let nv: usize = if head.ends_with("OFF") {
        toks.next()?.parse().ok()?
    } else {
        head.parse().ok()?
    };
    let nf: usize = toks.next()?.parse().ok()?;
    let _ne: usize = toks.next()?.parse().ok()?;
    let mut vertices = Vec::with_capacity(nv);
    for _ in 0..nv {
        let x: f64 = toks.next()?.parse().ok()?;
        let y: f64 = toks.next()?.parse().ok()?;
        let z: f64 = toks.next()?.parse().ok()?;
        vertices.push([x, y, z]);
    }
    // OFF allows per-vertex colours etc. only in COFF; plain files used here have xyz only.
    let mut faces = Vec::with_capacity(nf);
    for _ in 0..nf {
        let k: usize = toks.next()?.parse().ok()?;
        let mut idx = Vec::with_capacity(k);
        for _ in 0..k {
            idx.push(toks.next()?.parse::<u32>().ok()?);
        }
        for i in 1..k.saturating_sub(1) {
            faces.push([idx[0], idx[i], idx[i + 1]]);
        }
    }
    Some(OffMesh { vertices, faces })
}

/// Directory holding the CGAL sample meshes, extracting the Debian archive if needed.
pub fn cgal_dir() -> Option<PathBuf> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        let fixed = PathBuf::from("/tmp/cgal/data/meshes");
        if fixed.join("fandisk.off").exists() {
            return Some(fixed);
        }
        let tgz = Path::new("/usr/share/doc/libcgal-dev/data.tar.gz");
        if !tgz.exists() {
            return None;
        }
        let base = std::env::temp_dir().join("circmesh_mesh_tests_cgal");
        let dir = base.join("data/meshes");
        if dir.join("fandisk.off").exists() {
            return Some(dir);
        }
        let tmp = std::env::temp_dir().join(format!("circmesh_cgal_{}", std::process::id()));
        std::fs::create_dir_all(&tmp).ok()?;
        let ok = std::process::Command::new("tar")
            .arg("-xzf")
            .arg(tgz)
            .arg("-C")
            .arg(&tmp)
            .status()
            .ok()?
            .success();
        if !ok {
            return None;
        }
        // another test binary may have won the race; either way the target exists afterwards
        let _ = std::fs::rename(&tmp, &base);
        dir.join("fandisk.off").exists().then_some(dir)
    })
    .clone()
}

pub fn load(name: &str) -> Option<OffMesh> {
    let dir = cgal_dir();
    if dir.is_none() {
        eprintln!("CGAL sample meshes not available; skipping");
    }
    read_off(&dir?.join(name))
}

pub fn key(t: [u32; 3]) -> [u32; 3] {
    let mut k = t;
    k.sort_unstable();
    k
}

pub fn face_set(faces: &[[u32; 3]]) -> HashSet<[u32; 3]> {
    faces.iter().map(|&t| key(t)).collect()
}

/// Candidates of each face from each of its three vertices (`tri[0]` = predicting vertex).
pub fn candidates_from_faces(
    faces: &[[u32; 3]],
    rng: &mut Pcg64,
    conf: (f32, f32),
) -> Vec<Candidate> {
    let mut out = Vec::with_capacity(faces.len() * 3);
    for t in faces {
        for r in 0..3 {
            out.push(Candidate {
                tri: [t[r], t[(r + 1) % 3], t[(r + 2) % 3]],
                confidence: rng.random_range(conf.0..=conf.1),
            });
        }
    }
    out
}

/// Vertex adjacency lists of a face set.
pub fn adjacency(nv: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut adj = vec![Vec::new(); nv];
    for t in faces {
        for i in 0..3 {
            let (a, b) = (t[i], t[(i + 1) % 3]);
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    adj
}

/// `n` noise candidates: a random vertex with two random vertices of its 2-ring, 1 vote,
/// confidence in `conf`.
pub fn noise_candidates(
    nv: usize,
    faces: &[[u32; 3]],
    n: usize,
    rng: &mut Pcg64,
    conf: (f32, f32),
) -> Vec<Candidate> {
    let adj = adjacency(nv, faces);
    let mut out = Vec::with_capacity(n);
    let mut ring = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 20 * n + 100 {
        tries += 1;
        let v = rng.random_range(0..nv) as u32;
        ring.clear();
        for &a in &adj[v as usize] {
            ring.push(a);
            ring.extend_from_slice(&adj[a as usize]);
        }
        ring.sort_unstable();
        ring.dedup();
        ring.retain(|&w| w != v);
        if ring.len() < 2 {
            continue;
        }
        let a = ring[rng.random_range(0..ring.len())];
        let b = ring[rng.random_range(0..ring.len())];
        if a == b {
            continue;
        }
        out.push(Candidate {
            tri: [v, a, b],
            confidence: rng.random_range(conf.0..=conf.1),
        });
    }
    out
}

pub fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

/// Torus grid mesh with `nu * nv` vertices (closed, genus 1), jittered slightly.
pub fn torus(nu: usize, nv: usize, seed: u64) -> OffMesh {
    let mut r = rng(seed);
    let (big, small) = (1.0f64, 0.35f64);
    let mut vertices = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let u = (i as f64 + r.random_range(-0.15..0.15)) / nu as f64 * std::f64::consts::TAU;
            let v = (j as f64 + r.random_range(-0.15..0.15)) / nv as f64 * std::f64::consts::TAU;
            vertices.push([
                (big + small * v.cos()) * u.cos(),
                (big + small * v.cos()) * u.sin(),
                small * v.sin(),
            ]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    OffMesh { vertices, faces }
}
