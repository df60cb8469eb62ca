//! Mesh checks: manifoldness, boundary, components, orientation consistency. O(F log F).
//!
//! The only mesh check: assembly's reports, tiled runs (streamed) and `circmesh eval`
//! (`metrics::mesh_checks`) all count with it.

use super::topo::{ekey, fans, UnionFind};
use super::Mesh;
use rayon::prelude::*;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;

/// Topological summary of a triangle mesh.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MeshReport {
    pub vertices: usize,
    pub faces: usize,
    /// Faces with an out-of-range index or a repeated vertex (excluded from everything else).
    pub degenerate_faces: usize,
    /// Faces whose vertex set equals an earlier face's (counted once per extra copy).
    pub duplicate_faces: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    /// Edges with more than two faces.
    pub non_manifold_edges: usize,
    /// Edges with two faces that traverse them in the same direction.
    pub inconsistent_edges: usize,
    /// Vertices whose faces do not form exactly one fan: more than one edge-connected fan
    /// (e.g. two cones touching at their tips), or fans branching at an edge with more than
    /// two faces (both ends of a non-manifold edge).
    pub non_manifold_vertices: usize,
    /// Vertices referenced by no (valid) face.
    pub unused_vertices: usize,
    /// Connected components (faces connected through shared vertices).
    pub components: usize,
}

impl MeshReport {
    /// No non-manifold edge and no non-manifold vertex.
    pub fn is_manifold(&self) -> bool {
        self.non_manifold_edges == 0 && self.non_manifold_vertices == 0
    }
    /// Manifold without boundary.
    pub fn is_closed(&self) -> bool {
        self.is_manifold() && self.boundary_edges == 0
    }
    /// Every interior edge is used once in each direction.
    pub fn is_consistently_oriented(&self) -> bool {
        self.inconsistent_edges == 0
    }
}

/// Checks a mesh.
pub fn check_mesh(mesh: &Mesh) -> MeshReport {
    check_faces(mesh.vertices.len(), &mesh.faces)
}

fn valid(t: &[u32; 3], nv: usize) -> bool {
    t.iter().all(|&v| (v as usize) < nv) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
}

/// Checks faces over `n_vertices` vertices.
pub fn check_faces(n_vertices: usize, faces: &[[u32; 3]]) -> MeshReport {
    let mut part = check_range(n_vertices, faces, 0..n_vertices as u32, true);
    let mut comps = Components::new(n_vertices);
    faces.iter().for_each(|&t| comps.add(t));
    part.report.components = comps.count();
    part.report.non_manifold_vertices = part.bad_vertices.len();
    part.report
}

/// [`check_faces`] over faces read from a stream, holding about `faces_per_pass` faces in
/// memory at once. The vertices are split into ranges; one read of the stream sorts every face
/// into a bucket file (in `scratch`, removed on drop) per range it touches, and each bucket is
/// then checked alone. `read(sink)` must feed every face to `sink`; it is called once, so the
/// cost stays linear in the faces (re-reading the stream once per range was quadratic: 30
/// reads of 40M faces at 20M points). Used for meshes too large to check in memory.
pub fn check_faces_streamed<E: From<std::io::Error>>(
    n_vertices: usize,
    n_faces: usize,
    faces_per_pass: usize,
    scratch: &Path,
    mut read: impl FnMut(&mut dyn FnMut([u32; 3])) -> Result<(), E>,
) -> Result<MeshReport, E> {
    let passes = (3 * n_faces).div_ceil(faces_per_pass.max(1)).max(1);
    let step = n_vertices.div_ceil(passes).max(1);
    let n_buckets = n_vertices.div_ceil(step).max(1);
    let mut buckets = FaceBuckets::new(n_buckets, scratch)?;
    let mut comps = Components::new(n_vertices);
    let mut nf = 0usize;
    let mut failed: Option<std::io::Error> = None;
    read(&mut |t| {
        nf += 1;
        comps.add(t);
        // an invalid face is counted once, with the first range
        let mut seen = [usize::MAX; 3];
        match valid(&t, n_vertices) {
            true => seen = t.map(|v| v as usize / step),
            false => seen[0] = 0,
        }
        for (k, &b) in seen.iter().enumerate() {
            if b != usize::MAX && !seen[..k].contains(&b) {
                if let Err(e) = buckets.push(b, t) {
                    failed.get_or_insert(e);
                }
            }
        }
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    let mut total = MeshReport {
        vertices: n_vertices,
        faces: nf,
        components: comps.count(),
        ..Default::default()
    };
    let mut bad: Vec<u32> = Vec::new();
    for b in 0..n_buckets {
        let lo = (b * step).min(n_vertices) as u32;
        let hi = ((b + 1) * step).min(n_vertices) as u32;
        let sub = buckets.take(b)?;
        let part = check_range(n_vertices, &sub, lo..hi, b == 0);
        let r = part.report;
        total.degenerate_faces += r.degenerate_faces;
        total.duplicate_faces += r.duplicate_faces;
        total.edges += r.edges;
        total.boundary_edges += r.boundary_edges;
        total.non_manifold_edges += r.non_manifold_edges;
        total.inconsistent_edges += r.inconsistent_edges;
        total.unused_vertices += r.unused_vertices;
        bad.extend(part.bad_vertices);
    }
    bad.sort_unstable();
    bad.dedup();
    total.non_manifold_vertices = bad.len();
    Ok(total)
}

/// The faces of each vertex range of [`check_faces_streamed`]: in memory when there is one
/// range, else in anonymous temporary files (gone when closed, even after a crash).
enum FaceBuckets {
    Memory(Vec<[u32; 3]>),
    Files(Vec<Option<BufWriter<File>>>),
}

impl FaceBuckets {
    fn new(n: usize, scratch: &Path) -> std::io::Result<Self> {
        if n == 1 {
            return Ok(FaceBuckets::Memory(Vec::new()));
        }
        let files = (0..n)
            .map(|_| {
                Ok(Some(BufWriter::with_capacity(
                    1 << 16,
                    tempfile::tempfile_in(scratch)?,
                )))
            })
            .collect::<std::io::Result<_>>()?;
        Ok(FaceBuckets::Files(files))
    }

    fn push(&mut self, b: usize, t: [u32; 3]) -> std::io::Result<()> {
        match self {
            FaceBuckets::Memory(v) => {
                v.push(t);
                Ok(())
            }
            FaceBuckets::Files(w) => match &mut w[b] {
                Some(w) => w.write_all(bytemuck::cast_slice(&t)),
                None => Err(std::io::Error::other("face bucket already read")),
            },
        }
    }

    /// Bucket `b`'s faces, in the order they were pushed; its file is closed.
    fn take(&mut self, b: usize) -> std::io::Result<Vec<[u32; 3]>> {
        match self {
            FaceBuckets::Memory(v) => Ok(std::mem::take(v)),
            FaceBuckets::Files(w) => {
                let Some(writer) = w[b].take() else {
                    return Err(std::io::Error::other("face bucket already read"));
                };
                let mut file = writer.into_inner().map_err(|e| e.into_error())?;
                file.seek(SeekFrom::Start(0))?;
                let mut bytes = Vec::new();
                file.read_to_end(&mut bytes)?;
                Ok(bytes
                    .chunks_exact(12)
                    .map(bytemuck::pod_read_unaligned::<[u32; 3]>)
                    .collect())
            }
        }
    }
}

/// Counts the components of valid faces (connected through shared vertices), face by face.
struct Components {
    uf: UnionFind,
    used: Vec<bool>,
}

impl Components {
    fn new(nv: usize) -> Self {
        Components {
            uf: UnionFind::new(nv),
            used: vec![false; nv],
        }
    }

    fn add(&mut self, t: [u32; 3]) {
        if valid(&t, self.used.len()) {
            self.uf.union(t[0], t[1]);
            self.uf.union(t[1], t[2]);
            self.used[t[0] as usize] = true;
        }
    }

    fn count(mut self) -> usize {
        let mut roots: Vec<u32> = (0..self.used.len() as u32)
            .filter(|&v| self.used[v as usize])
            .map(|v| self.uf.find(v))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        roots.len()
    }
}

/// The checks of the vertices in `range` (edges and duplicates counted at their smallest
/// vertex), given every face that touches the range; `count_invalid`: also count the invalid
/// faces in `faces`. Non-manifold vertices come back as a list (a non-manifold edge marks
/// vertices outside the range too); `components` is not computed here.
struct RangeCheck {
    report: MeshReport,
    bad_vertices: Vec<u32>,
}

fn check_range(
    nv: usize,
    faces: &[[u32; 3]],
    range: std::ops::Range<u32>,
    count_invalid: bool,
) -> RangeCheck {
    let good: Vec<[u32; 3]> = faces.iter().copied().filter(|t| valid(t, nv)).collect();
    let mut rep = MeshReport {
        vertices: nv,
        faces: faces.len(),
        degenerate_faces: if count_invalid {
            faces.len() - good.len()
        } else {
            0
        },
        ..Default::default()
    };
    // duplicates (at the smallest vertex)
    let mut keys: Vec<[u32; 3]> = good
        .iter()
        .map(|t| {
            let mut k = *t;
            k.sort_unstable();
            k
        })
        .filter(|k| range.contains(&k[0]))
        .collect();
    keys.par_sort_unstable();
    rep.duplicate_faces = keys.windows(2).filter(|w| w[0] == w[1]).count();
    drop(keys);
    // edges (at the smaller vertex): (key, forward?)
    let mut er: Vec<(u64, bool)> = good
        .par_iter()
        .flat_map_iter(|t| (0..3).map(move |i| (ekey(t[i], t[(i + 1) % 3]), t[i] < t[(i + 1) % 3])))
        .filter(|e| range.contains(&((e.0 >> 32) as u32)))
        .collect();
    er.par_sort_unstable();
    let mut nm_edge_verts: Vec<u32> = Vec::new();
    let mut i = 0;
    while i < er.len() {
        let mut j = i;
        while j < er.len() && er[j].0 == er[i].0 {
            j += 1;
        }
        rep.edges += 1;
        match j - i {
            1 => rep.boundary_edges += 1,
            2 => {
                if er[i].1 == er[i + 1].1 {
                    rep.inconsistent_edges += 1;
                }
            }
            _ => {
                rep.non_manifold_edges += 1;
                nm_edge_verts.push((er[i].0 >> 32) as u32);
                nm_edge_verts.push(er[i].0 as u32);
            }
        }
        i = j;
    }
    drop(er);
    // vertex stars: (v, link edge)
    let mut star: Vec<(u32, [u32; 2])> = good
        .par_iter()
        .flat_map_iter(|t| {
            [
                (t[0], [t[1], t[2]]),
                (t[1], [t[2], t[0]]),
                (t[2], [t[0], t[1]]),
            ]
        })
        .filter(|s| range.contains(&s.0))
        .collect();
    star.par_sort_unstable_by_key(|s| s.0);
    // split into per-vertex ranges
    let mut ranges: Vec<(u32, usize, usize)> = Vec::new();
    let mut i = 0;
    while i < star.len() {
        let mut j = i;
        while j < star.len() && star[j].0 == star[i].0 {
            j += 1;
        }
        ranges.push((star[i].0, i, j));
        i = j;
    }
    rep.unused_vertices = range.len() - ranges.len();
    let mut bad: Vec<u32> = ranges
        .par_iter()
        .map_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(link, comp, scratch), &(v, s, e)| {
                link.clear();
                link.extend(star[s..e].iter().map(|x| x.1));
                let (nf, mult) = fans(link, comp, scratch);
                // A manifold vertex has a disk (half-disk on the boundary) around it: its
                // link is one path or one cycle. Several fans break that (two cones touching
                // at a tip), and so does an edge at `v` with more than two faces even when
                // those faces are edge-connected, since the link branches there. Counting
                // only disconnected fans (the old `eval` rule) gave 0 for both ends of three
                // triangles sharing one edge, which is no surface.
                (nf > 1 || mult > 2).then_some(v)
            },
        )
        .flatten()
        .collect();
    bad.extend(nm_edge_verts);
    bad.par_sort_unstable();
    bad.dedup();
    RangeCheck {
        report: rep,
        bad_vertices: bad,
    }
}
