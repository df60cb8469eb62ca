//! Area-uniform surface sampling in the reference's normalised frame, and a `.npy` dump of the
//! samples so an independent script can recompute the metrics.

use super::MetricsError;
use crate::cloud::{Bbox, Frame};
use crate::mesh::Mesh;
use glam::DVec3;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::Path;

/// Surface samples with the unit normal of the face each was drawn from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    pub points: Vec<[f64; 3]>,
    pub normals: Vec<[f64; 3]>,
}

impl Samples {
    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The samples whose `mask` entry is true.
    pub fn subset(&self, mask: &[bool]) -> Samples {
        let pick = |v: &[[f64; 3]]| {
            v.iter()
                .zip(mask)
                .filter(|(_, &m)| m)
                .map(|(p, _)| *p)
                .collect()
        };
        Samples {
            points: pick(&self.points),
            normals: pick(&self.normals),
        }
    }
}

/// The evaluation frame: centred on the reference's bbox and scaled by its diagonal, so the
/// reference has diagonal 1. Only vertices used by faces count, since they define the surface.
pub fn reference_frame(reference: &Mesh) -> Result<Frame, MetricsError> {
    let n = reference.vertices.len();
    let used = reference
        .faces
        .iter()
        .flatten()
        .filter(|&&v| (v as usize) < n)
        .map(|&v| &reference.vertices[v as usize]);
    let bbox = Bbox::of(used).ok_or(MetricsError::NoArea { which: "reference" })?;
    let diagonal = bbox.diagonal();
    if !(diagonal > 0.0 && diagonal.is_finite()) {
        return Err(MetricsError::DegenerateReference { diagonal });
    }
    Ok(Frame {
        centre: bbox.centre(),
        scale: diagonal,
    })
}

/// Draws `n` area-uniform samples of `mesh` in `frame`, deterministically from `seed`.
/// Faces with zero or non-finite area are never drawn.
pub fn sample_surface(
    mesh: &Mesh,
    which: &'static str,
    frame: &Frame,
    n: usize,
    seed: u64,
) -> Result<Samples, MetricsError> {
    let nv = mesh.vertices.len();
    let local: Vec<DVec3> = mesh
        .vertices
        .iter()
        .map(|p| DVec3::from_array(frame.to_local(p)))
        .collect();
    let mut cumulative = Vec::with_capacity(mesh.faces.len());
    let mut normals = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0f64;
    for (face, tri) in mesh.faces.iter().enumerate() {
        if let Some(&index) = tri.iter().find(|&&v| v as usize >= nv) {
            return Err(MetricsError::BadIndex {
                which,
                face,
                index,
                vertices: nv,
            });
        }
        let [a, b, c] = tri.map(|v| local[v as usize]);
        let nrm = (b - a).cross(c - a);
        let len = nrm.length();
        let area = if len.is_finite() && len > 0.0 {
            0.5 * len
        } else {
            0.0
        };
        total += area;
        cumulative.push(total);
        normals.push(if area > 0.0 {
            (nrm / len).to_array()
        } else {
            [0.0; 3]
        });
    }
    if !(total > 0.0 && total.is_finite()) {
        return Err(MetricsError::NoArea { which });
    }
    let last_positive = normals.iter().rposition(|n| *n != [0.0; 3]).unwrap_or(0);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut out = Samples {
        points: Vec::with_capacity(n),
        normals: Vec::with_capacity(n),
    };
    for _ in 0..n {
        let u = rng.random::<f64>() * total;
        // First face whose cumulative area exceeds u: zero-area faces are skipped this way.
        let face = cumulative.partition_point(|&c| c <= u).min(last_positive);
        let [a, b, c] = mesh.faces[face].map(|v| local[v as usize]);
        let s = rng.random::<f64>().sqrt();
        let r = rng.random::<f64>();
        let (wa, wb, wc) = (1.0 - s, s * (1.0 - r), s * r);
        out.points.push((wa * a + wb * b + wc * c).to_array());
        out.normals.push(normals[face]);
    }
    Ok(out)
}

/// Writes samples as a NumPy `.npy` array of shape (N, 6): x y z nx ny nz, little-endian f64.
pub fn write_samples_npy(path: &Path, samples: &Samples) -> std::io::Result<()> {
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, 6), }}",
        samples.len()
    );
    // Magic (6) + version (2) + length (2) + header must be a multiple of 64, ending in '\n'.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    w.write_all(b"\x93NUMPY\x01\x00")?;
    let len = u16::try_from(header.len()).map_err(std::io::Error::other)?;
    w.write_all(&len.to_le_bytes())?;
    w.write_all(header.as_bytes())?;
    for (p, n) in samples.points.iter().zip(&samples.normals) {
        for v in p.iter().chain(n) {
            w.write_all(&v.to_le_bytes())?;
        }
    }
    w.flush()
}
