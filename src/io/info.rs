//! `circmesh info`: a short summary of an input file.

use super::{attribute_fields, read_input, AttributeField, InputError, InputFormat};
use crate::cloud::{mean_spacing, Bbox, PointCloud, ValidateOptions};
use std::fmt;
use std::path::{Path, PathBuf};

/// What `circmesh info` prints.
#[derive(Debug, Clone, PartialEq)]
pub struct FileInfo {
    pub path: PathBuf,
    pub format: InputFormat,
    pub points: usize,
    /// Triangles after fan triangulation; `None` for formats or files without faces.
    pub faces: Option<usize>,
    /// Bounding box of the finite points.
    pub bbox: Option<Bbox>,
    pub non_finite: usize,
    pub duplicates: usize,
    /// Mean distance to the nearest distinct point.
    pub mean_spacing: Option<f64>,
    /// Why the cloud could not be meshed with default options, if it could not.
    pub problem: Option<String>,
    /// The per-point attributes (what `mesh --attributes` chooses from).
    pub attributes: Vec<AttributeField>,
}

/// Reads `path` and summarises it. Fails only when the file itself cannot be read.
pub fn info(path: &Path) -> Result<FileInfo, InputError> {
    let data = read_input(path, true)?;
    let cloud = PointCloud {
        points: data.points,
    };
    let stats = cloud.stats();
    let problem = cloud
        .validate(&ValidateOptions::default())
        .err()
        .map(|e| e.to_string());
    Ok(FileInfo {
        path: path.to_path_buf(),
        format: data.format,
        points: cloud.len(),
        faces: data.faces.map(|f| f.len()).filter(|&n| n > 0),
        bbox: stats.bbox,
        non_finite: stats.non_finite,
        duplicates: stats.duplicates,
        mean_spacing: mean_spacing(&cloud.points, &stats.usable),
        problem,
        attributes: attribute_fields(path)?,
    })
}

impl FileInfo {
    /// The summary as one JSON object (`circmesh info --json`); coordinates as exact numbers.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "file": self.path.display().to_string(),
            "format": self.format.to_string(),
            "points": self.points,
            "faces": self.faces,
            "non_finite": self.non_finite,
            "duplicates": self.duplicates,
            "bbox": self.bbox.map(|b| serde_json::json!({
                "min": b.min,
                "max": b.max,
                "diagonal": b.diagonal(),
            })),
            "mean_spacing": self.mean_spacing,
            "meshable": self.problem.is_none(),
            "problem": self.problem,
            "attributes": self.attributes.iter().map(|a| serde_json::json!({
                "name": a.name,
                "type": a.ty.ply_name(),
            })).collect::<Vec<_>>(),
        })
    }
}

/// Plain decimals for everyday magnitudes, scientific notation for tiny or huge ones.
fn num(x: f64) -> String {
    if x == 0.0 || (1e-3..1e7).contains(&x.abs()) {
        format!("{x:.6}")
    } else {
        format!("{x:.6e}")
    }
}

fn fmt_point(p: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", num(p[0]), num(p[1]), num(p[2]))
}

impl fmt::Display for FileInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file:        {}", self.path.display())?;
        writeln!(f, "format:      {}", self.format)?;
        writeln!(
            f,
            "points:      {} ({} NaN/Inf, {} exact duplicates)",
            self.points, self.non_finite, self.duplicates
        )?;
        if let Some(n) = self.faces {
            writeln!(f, "faces:       {n} triangles")?;
        }
        match &self.bbox {
            Some(b) => writeln!(
                f,
                "bbox:        {} .. {} (diagonal {})",
                fmt_point(&b.min),
                fmt_point(&b.max),
                num(b.diagonal())
            )?,
            None => writeln!(f, "bbox:        none (no finite points)")?,
        }
        match self.mean_spacing {
            Some(s) => writeln!(
                f,
                "NN spacing:  {} (mean distance to nearest point)",
                num(s)
            )?,
            None => writeln!(f, "NN spacing:  n/a")?,
        }
        if !self.attributes.is_empty() {
            let list: Vec<String> = self
                .attributes
                .iter()
                .map(|a| format!("{} ({})", a.name, a.ty.ply_name()))
                .collect();
            writeln!(f, "attributes:  {}", list.join(", "))?;
        }
        match &self.problem {
            None => write!(f, "meshable:    yes"),
            Some(p) => write!(f, "meshable:    no: {p}"),
        }
    }
}
