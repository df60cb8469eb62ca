//! Extension passes: a manifold mesh grown by a further, lower-ranked soup of triangles under
//! the same rules as the first selection (edge- and vertex-manifold, orientable, no folds).
//!
//! The faces already selected are passed to [`select_manifold_free_winding`] as fixed faces,
//! but only those touching a vertex of the new soup: their vertices' stars are then complete,
//! every other vertex is frozen (takes no new face, not even a pinch repair), so the pass costs
//! in proportion to the open region, not to the mesh. Each fixed face's orientation group is
//! its connected component in the whole mesh, so a new face that would make a component
//! non-orientable through a path outside the open region is still refused. A caller that
//! knows more of the mesh than `faces` (a tile, whose faces are tied to others through earlier
//! tiles) passes orientation groups per face: faces of one group count as one component.

use super::edges::FaceEdges;
use super::manifold::{select_manifold_free_winding, ManifoldOptions, ManifoldStats};
use super::soup::{SoupTriangle, TriangleSoup};
use rayon::prelude::*;

/// `true` for every vertex that can still take a face: it has no face, or one of its edges has
/// a single face (its fan is open). `faces` must be edge- and vertex-manifold.
pub fn open_vertices(n_vertices: usize, faces: &[[u32; 3]]) -> Vec<bool> {
    let mut edges: Vec<u64> = faces
        .par_iter()
        .flat_map_iter(|t| (0..3).map(move |i| super::topo::ekey(t[i], t[(i + 1) % 3])))
        .collect();
    edges.par_sort_unstable();
    let mut used = vec![false; n_vertices];
    for t in faces {
        for &v in t {
            if let Some(u) = used.get_mut(v as usize) {
                *u = true;
            }
        }
    }
    let mut open: Vec<bool> = used.iter().map(|&u| !u).collect();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        if j - i == 1 {
            for v in [(edges[i] >> 32) as usize, edges[i] as u32 as usize] {
                if let Some(o) = open.get_mut(v) {
                    *o = true;
                }
            }
        }
        i = j;
    }
    open
}

/// Keeps the soup triangles whose three vertices are all open (`open[v]`): any other one would
/// be refused by the selection anyway (a closed fan takes no more faces).
pub fn retain_open(soup: &mut TriangleSoup, open: &[bool]) {
    soup.triangles.retain(|t| {
        t.key
            .iter()
            .all(|&v| open.get(v as usize).copied().unwrap_or(false))
    });
}

/// Grows `faces` (edge- and vertex-manifold, consistently wound within each connected
/// component) by the triangles of `extra` that the selection rules accept, in `extra`'s
/// priority order, after all of `faces`. `faces` stays manifold and consistently wound (whole
/// components may be flipped). `groups` (per face of `faces`, `u32::MAX` for none): faces with
/// the same group are in one component whatever `faces` connects, so `faces` must be
/// consistently wound across each group too. Returns the selection counters; `faces` counts
/// the faces added.
pub fn extend_manifold(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    extra: &TriangleSoup,
    opts: &ManifoldOptions,
    groups: Option<&[u32]>,
) -> ManifoldStats {
    let mut edges = FaceEdges::new(vertices.len(), faces);
    extend_manifold_indexed(vertices, faces, &mut edges, extra, opts, groups)
}

/// [`extend_manifold`] with the edge index of `faces`, which it keeps up to date.
pub(crate) fn extend_manifold_indexed(
    vertices: &[[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    edges: &mut FaceEdges,
    extra: &TriangleSoup,
    opts: &ManifoldOptions,
    groups: Option<&[u32]>,
) -> ManifoldStats {
    let nv = vertices.len();
    if extra.is_empty() {
        return ManifoldStats::default();
    }
    debug_assert_eq!(edges.len(), faces.len());
    let mut in_soup = vec![false; nv];
    for t in &extra.triangles {
        for &v in &t.key {
            if let Some(x) = in_soup.get_mut(v as usize) {
                *x = true;
            }
        }
    }
    // orientation components: faces joined across their shared edges (on a vertex-manifold
    // mesh the same as vertex-connected; a tile's faces may meet at a pinch before its fans
    // are resolved, and a pinch ties no windings), and the faces of one group
    let nf = faces.len();
    let valid = |t: &[u32; 3]| t.iter().all(|&v| (v as usize) < nv);
    let mut uf = edges.components();
    if let Some(g) = groups {
        let mut first: super::topo::FxMap<u32, u32> = super::topo::fx_map_with_capacity(64);
        for (f, &id) in g.iter().enumerate().take(nf) {
            if id != u32::MAX {
                let rep = *first.entry(id).or_insert(f as u32);
                uf.union(rep, f as u32);
            }
        }
    }
    let touching: Vec<u32> = faces
        .iter()
        .enumerate()
        .filter(|(_, t)| {
            t.iter()
                .any(|&v| in_soup.get(v as usize).copied().unwrap_or(false))
        })
        .map(|(f, _)| f as u32)
        .collect();
    let fixed: Vec<[u32; 3]> = touching.iter().map(|&f| faces[f as usize]).collect();
    let group: Vec<u32> = touching.iter().map(|&f| uf.find(f)).collect();
    let local = LocalVertices::new(vertices, extra, &fixed);
    let frozen: Vec<bool> = local.global.iter().map(|&g| !in_soup[g as usize]).collect();
    drop(in_soup);
    let soup = local.soup(extra);
    let fixed_local: Vec<[u32; 3]> = fixed.iter().map(|t| t.map(|v| local.of(v))).collect();
    let (mut sel, stats) =
        select_manifold_free_winding(&local.coords, &soup, &fixed_local, &group, &frozen, opts);
    for f in sel.faces.iter_mut().filter(|f| f.fixed.is_none()) {
        f.tri = f.tri.map(|l| local.global[l as usize]);
    }
    // components whose fixed faces came back reversed are flipped as a whole
    let mut flip_root = vec![false; 0];
    for f in &sel.faces {
        if let (Some(i), true) = (f.fixed, f.flipped) {
            if flip_root.is_empty() {
                flip_root = vec![false; nf];
            }
            flip_root[group[i as usize] as usize] = true;
        }
    }
    if !flip_root.is_empty() {
        for (f, t) in faces.iter_mut().enumerate() {
            if valid(t) && flip_root[uf.find(f as u32) as usize] {
                t.swap(1, 2);
            }
        }
    }
    faces.extend(
        sel.faces
            .iter()
            .filter(|f| f.fixed.is_none())
            .map(|f| f.tri),
    );
    edges.append(faces);
    stats
}

/// The vertices of a selection's soup and fixed faces, renumbered in ascending order: the
/// selection holds ~40 bytes per vertex it is given, and each completion round selects a few
/// thousand triangles among a seam batch's (or a cloud's) million vertices. The order is kept,
/// so ties broken by index break the same way and the selection is the same.
struct LocalVertices {
    /// Global index of each local vertex, ascending.
    global: Vec<u32>,
    coords: Vec<[f64; 3]>,
    /// Global vertices in range (an index beyond stays beyond: invalid either way).
    n_global: u32,
}

impl LocalVertices {
    fn new(vertices: &[[f64; 3]], extra: &TriangleSoup, fixed: &[[u32; 3]]) -> Self {
        let n_global = vertices.len() as u32;
        let soup = extra.triangles.iter().flat_map(|t| t.key);
        let mut global: Vec<u32> = soup
            .chain(fixed.iter().flatten().copied())
            .filter(|&v| v < n_global)
            .collect();
        global.sort_unstable();
        global.dedup();
        let coords = global.iter().map(|&g| vertices[g as usize]).collect();
        LocalVertices {
            global,
            coords,
            n_global,
        }
    }

    /// The local index of global vertex `v` (one of those given, or out of range).
    fn of(&self, v: u32) -> u32 {
        match self.global.binary_search(&v) {
            Ok(l) => l as u32,
            Err(_) => self.global.len() as u32 + v.saturating_sub(self.n_global),
        }
    }

    /// `extra` in local indices (still sorted keys, in the same order).
    fn soup(&self, extra: &TriangleSoup) -> TriangleSoup {
        TriangleSoup {
            triangles: extra
                .triangles
                .iter()
                .map(|t| SoupTriangle {
                    key: t.key.map(|v| self.of(v)),
                    ..*t
                })
                .collect(),
            dropped: extra.dropped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of four triangles; the two end ones are given, the two middle ones offered.
    /// The ends are wound against each other: unrelated, the middle joins them (one end is
    /// flipped); tied in one group (connected elsewhere the way they are wound), joining them
    /// would make the surface non-orientable: the second middle face is refused, and the first
    /// alone would leave a pinched vertex, so nothing is added.
    #[test]
    fn groups_tie_components_not_connected_here() {
        let v = [
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 1.0, 0.0],
        ];
        let ends = vec![[0, 2, 1], [3, 5, 4]];
        // three votes each: a one-vote triangle may not start a second fan at vertex 3
        let middle = TriangleSoup {
            triangles: [[1, 2, 3], [2, 3, 4]]
                .map(|key| SoupTriangle {
                    key,
                    votes: 3,
                    confidence: 1.0,
                })
                .to_vec(),
            dropped: 0,
        };
        let opts = ManifoldOptions::default();
        let mut free = ends.clone();
        extend_manifold(&v, &mut free, &middle, &opts, None);
        assert_eq!(free.len(), 4, "{free:?}");
        let mut tied = ends.clone();
        let groups = [7; 2];
        let st = extend_manifold(&v, &mut tied, &middle, &opts, Some(&groups));
        assert_eq!(tied.len(), 2, "{tied:?}");
        assert!(st.refused_orientation >= 1, "{st:?}");
        assert_eq!(&tied[..2], &ends[..], "a tied group is not flipped apart");
    }

    /// Random candidates among near vertices of a jittered 10 x 10 grid, sorted and distinct.
    fn random_soup(rng: &mut rand_pcg::Pcg64, n: usize, count: usize) -> TriangleSoup {
        use rand::Rng;
        let mut keys = std::collections::BTreeMap::new();
        for _ in 0..count {
            let a = rng.random_range(0..n * n);
            let mut near = || {
                let (x, y) = ((a % n) as i64, (a / n) as i64);
                let nx = (x + rng.random_range(-2..=2)).clamp(0, n as i64 - 1);
                let ny = (y + rng.random_range(-2..=2)).clamp(0, n as i64 - 1);
                (ny * n as i64 + nx) as u32
            };
            let mut key = [a as u32, near(), near()];
            key.sort_unstable();
            if key[0] != key[1] && key[1] != key[2] {
                let votes = rng.random_range(1..=3u8);
                keys.insert(key, (votes, rng.random_range(0.0..1.0f32)));
            }
        }
        TriangleSoup {
            triangles: keys
                .into_iter()
                .map(|(key, (votes, confidence))| SoupTriangle {
                    key,
                    votes,
                    confidence,
                })
                .collect(),
            dropped: 0,
        }
    }

    /// What `LocalVertices` relies on: the selection around fixed faces is the same when the
    /// vertices are renumbered in the same order with unused ones between them (ties broken by
    /// index break the same way), faces, windings, labels and counters alike.
    #[test]
    fn selection_is_the_same_on_vertices_renumbered_in_order() {
        use crate::mesh::LabelledFace;
        use rand::{Rng, SeedableRng};
        let (n, mut added) = (10usize, 0);
        for seed in 0..30u64 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let verts: Vec<[f64; 3]> = (0..n * n)
                .map(|i| {
                    let j = |rng: &mut rand_pcg::Pcg64| rng.random_range(-0.3..0.3);
                    [
                        (i % n) as f64 + j(&mut rng),
                        (i / n) as f64 + j(&mut rng),
                        0.0,
                    ]
                })
                .collect();
            let opts = ManifoldOptions::default();
            let (given, _) =
                crate::mesh::select_manifold(&verts, &random_soup(&mut rng, n, 150), &opts);
            let extra = random_soup(&mut rng, n, 250);
            let groups: Vec<u32> = (0..given.len() as u32).map(|f| f % 3).collect();
            let frozen: Vec<bool> = (0..n * n).map(|v| v % 7 == 0).collect();
            // vertex i becomes 3i + i % 3; the others lie far away and take no face
            let wide = |v: u32| 3 * v + v % 3;
            let mut wide_verts = vec![[1e3, 1e3, 1e3]; 3 * n * n];
            let mut wide_frozen = vec![false; 3 * n * n];
            for v in 0..n * n {
                wide_verts[wide(v as u32) as usize] = verts[v];
                wide_frozen[wide(v as u32) as usize] = frozen[v];
            }
            let wide_given: Vec<[u32; 3]> = given.iter().map(|t| t.map(wide)).collect();
            let mut wide_extra = extra.clone();
            for t in &mut wide_extra.triangles {
                t.key = t.key.map(wide);
            }
            let (a, sa) =
                select_manifold_free_winding(&verts, &extra, &given, &groups, &frozen, &opts);
            let (b, sb) = select_manifold_free_winding(
                &wide_verts,
                &wide_extra,
                &wide_given,
                &groups,
                &wide_frozen,
                &opts,
            );
            let widened: Vec<LabelledFace> = a
                .faces
                .iter()
                .map(|f| LabelledFace {
                    tri: f.tri.map(wide),
                    ..*f
                })
                .collect();
            assert_eq!((widened, sa), (b.faces, sb), "seed {seed}");
            added += a.faces.iter().filter(|f| f.fixed.is_none()).count();
        }
        assert!(added > 100, "{added} faces added");
    }
}
