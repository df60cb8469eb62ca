//! Per-point attributes carried from the input to the output vertices: colours, normals,
//! intensity, the LAS fields, any extra PLY property, PCD fields, extra text columns. Each has
//! a name and a type (the PLY scalar types); values travel as f64, which holds every value of
//! every one of those types exactly, row-major (one row of `fields.len()` values per point).
//! `--attributes none|all|LIST` picks which ones are written ([`AttributeSelection`]).

use super::error::OutputError;
pub use super::ply_header::Scalar as AttributeType;
use super::write::MeshFormat;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// One attribute of the input's points.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttributeField {
    pub name: String,
    pub ty: AttributeType,
}

impl AttributeField {
    pub fn new(name: impl Into<String>, ty: AttributeType) -> Self {
        AttributeField {
            name: name.into(),
            ty,
        }
    }
}

/// The attribute values of a cloud held in memory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Attributes {
    pub fields: Vec<AttributeField>,
    /// Row-major: point `i`'s values are `values[i * w..(i + 1) * w]`, `w = fields.len()`.
    pub values: Vec<f64>,
}

impl Attributes {
    /// Point `i`'s values (empty without fields).
    pub fn row(&self, i: usize) -> &[f64] {
        let w = self.fields.len();
        &self.values[i * w..(i + 1) * w]
    }

    /// The number of points the values are for (0 without fields).
    pub fn points(&self) -> usize {
        self.values
            .len()
            .checked_div(self.fields.len())
            .unwrap_or(0)
    }

    /// Only the fields at `pick`, in that order.
    pub fn select(&self, pick: &[usize]) -> Attributes {
        let mut values = Vec::with_capacity(self.points() * pick.len());
        project(&self.values, self.fields.len(), pick, &mut values);
        Attributes {
            fields: pick.iter().map(|&i| self.fields[i].clone()).collect(),
            values,
        }
    }
}

/// Appends the columns `pick` of the rows in `values` (rows of `width` values) to `out`.
pub fn project(values: &[f64], width: usize, pick: &[usize], out: &mut Vec<f64>) {
    if width == 0 || pick.is_empty() {
        return;
    }
    for row in values.chunks_exact(width) {
        out.extend(pick.iter().map(|&k| row[k]));
    }
}

/// Which attributes a run writes (`--attributes`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum AttributeSelection {
    /// Positions only.
    None,
    /// Every attribute of the input, in the input's order.
    #[default]
    All,
    /// These, in this order; a name the input does not have is an error before any work.
    List(Vec<String>),
}

impl FromStr for AttributeSelection {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "none" => return Ok(AttributeSelection::None),
            "all" => return Ok(AttributeSelection::All),
            _ => {}
        }
        let mut names: Vec<String> = Vec::new();
        for name in s.split(',').map(str::trim) {
            if name.is_empty() {
                return Err(format!(
                    "'{s}' has an empty name (expected none, all or names separated by commas)"
                ));
            }
            if names.iter().any(|n| n == name) {
                return Err(format!("'{s}' names '{name}' twice"));
            }
            names.push(name.to_string());
        }
        Ok(AttributeSelection::List(names))
    }
}

/// Names in `--attributes` that the input does not have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct UnknownAttributes {
    pub unknown: Vec<String>,
    pub available: Vec<String>,
}

impl fmt::Display for UnknownAttributes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let quoted = |names: &[String]| {
            names
                .iter()
                .map(|n| format!("'{n}'"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        write!(f, "the input has no attribute {}; ", quoted(&self.unknown))?;
        if self.available.is_empty() {
            write!(f, "it has none")
        } else {
            write!(f, "it has {}", quoted(&self.available))
        }
    }
}

impl AttributeSelection {
    /// Whether any attribute is wanted (readers skip attribute work otherwise).
    pub fn wants_any(&self) -> bool {
        *self != AttributeSelection::None
    }

    /// The indices in `fields` of the attributes to write, in output order.
    pub fn pick(&self, fields: &[AttributeField]) -> Result<Vec<usize>, UnknownAttributes> {
        match self {
            AttributeSelection::None => Ok(Vec::new()),
            AttributeSelection::All => Ok((0..fields.len()).collect()),
            AttributeSelection::List(names) => {
                let found: Vec<Option<usize>> = names
                    .iter()
                    .map(|n| fields.iter().position(|f| &f.name == n))
                    .collect();
                let unknown: Vec<String> = names
                    .iter()
                    .zip(&found)
                    .filter(|(_, i)| i.is_none())
                    .map(|(n, _)| n.clone())
                    .collect();
                if !unknown.is_empty() {
                    return Err(UnknownAttributes {
                        unknown,
                        available: fields.iter().map(|f| f.name.clone()).collect(),
                    });
                }
                Ok(found.into_iter().flatten().collect())
            }
        }
    }
}

/// Makes names usable as PLY property names, once each: whitespace becomes `_`, an empty
/// name, a coordinate's (`x`, `y`, `z`) or a repeated one gets a suffix.
pub(crate) fn unique_names(fields: &mut [AttributeField]) {
    // a set, not a list: 40,000 properties took seconds of string compares
    let mut seen: std::collections::HashSet<String> = ["x", "y", "z"].map(String::from).into();
    for f in fields {
        let mut base: String = f
            .name
            .chars()
            .map(|c| if c.is_whitespace() { '_' } else { c })
            .collect();
        if base.is_empty() {
            base = "attribute".into();
        }
        let mut name = base.clone();
        let mut k = 2;
        while seen.contains(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        seen.insert(name.clone());
        f.name = name;
    }
}

/// The red, green and blue fields (named `red`/`green`/`blue` or `r`/`g`/`b`, any case) and
/// the value of full intensity for each (255 for uchar, 65535 for ushort, 1 for floats): what
/// OBJ's `v x y z r g b` needs.
pub fn colour_fields(fields: &[AttributeField]) -> Option<([usize; 3], [f64; 3])> {
    let find = |names: [&str; 2]| {
        fields
            .iter()
            .position(|f| names.iter().any(|n| f.name.eq_ignore_ascii_case(n)))
    };
    let at = [
        find(["red", "r"])?,
        find(["green", "g"])?,
        find(["blue", "b"])?,
    ];
    let full = at.map(|i| match fields[i].ty {
        AttributeType::U16 => 65535.0,
        AttributeType::F32 | AttributeType::F64 => 1.0,
        _ => 255.0,
    });
    Some((at, full))
}

/// The attributes a run writes: the chosen fields the output format stores, their indices
/// among the input's fields, and the names of the chosen ones it cannot store.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OutputAttributes {
    pub fields: Vec<AttributeField>,
    pub pick: Vec<usize>,
    pub dropped: Vec<String>,
    /// How many attributes the input has (the width of the rows `pick` indexes).
    pub input_width: usize,
}

impl OutputAttributes {
    /// Chooses among the input's `fields` (of the file `input`) by `selection` for `format`;
    /// a name the input does not have is an error.
    pub fn choose(
        input: &Path,
        fields: &[AttributeField],
        selection: &AttributeSelection,
        format: MeshFormat,
    ) -> Result<OutputAttributes, OutputError> {
        let chosen = selection
            .pick(fields)
            .map_err(|error| OutputError::UnknownAttributes {
                input: input.to_path_buf(),
                error,
            })?;
        let picked: Vec<AttributeField> = chosen.iter().map(|&i| fields[i].clone()).collect();
        let mut out = OutputAttributes {
            input_width: fields.len(),
            ..OutputAttributes::default()
        };
        for ((field, i), stored) in picked.iter().zip(&chosen).zip(format.stores(&picked)) {
            if stored {
                out.fields.push(field.clone());
                out.pick.push(*i);
            } else {
                out.dropped.push(field.name.clone());
            }
        }
        Ok(out)
    }

    /// The one warning line for attributes `format` cannot store, if any were chosen.
    pub fn dropped_note(&self, format: MeshFormat) -> Option<String> {
        if self.dropped.is_empty() {
            return None;
        }
        let what = match format {
            MeshFormat::Obj => "OBJ stores only vertex colours",
            _ => "this format stores no vertex attributes",
        };
        Some(format!(
            "warning: {} ({}): {} not written (.ply keeps every attribute; --attributes none \
             silences this)",
            what,
            format.name(),
            self.dropped.join(", ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields(names: &[&str]) -> Vec<AttributeField> {
        names
            .iter()
            .map(|n| AttributeField::new(*n, AttributeType::U8))
            .collect()
    }

    #[test]
    fn selections_parse_and_pick_in_their_order() {
        let f = fields(&["red", "green", "blue", "intensity"]);
        let all: AttributeSelection = "all".parse().unwrap();
        assert_eq!(all.pick(&f).unwrap(), vec![0, 1, 2, 3]);
        let none: AttributeSelection = "none".parse().unwrap();
        assert!(none.pick(&f).unwrap().is_empty() && !none.wants_any());
        let list: AttributeSelection = "intensity, red".parse().unwrap();
        assert_eq!(list.pick(&f).unwrap(), vec![3, 0]);
        let err = "red,alpha,nx"
            .parse::<AttributeSelection>()
            .unwrap()
            .pick(&f)
            .unwrap_err();
        assert_eq!(err.unknown, vec!["alpha", "nx"]);
        assert!(err.to_string().contains("'alpha', 'nx'"), "{err}");
        assert!("red,,blue".parse::<AttributeSelection>().is_err());
        assert!("red,red".parse::<AttributeSelection>().is_err());
        assert!("".parse::<AttributeSelection>().is_err());
    }

    #[test]
    fn names_become_unique_ply_names_and_rows_project() {
        let mut f = fields(&["x", "a b", "a_b", "", "gid"]);
        unique_names(&mut f);
        let names: Vec<&str> = f.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x_2", "a_b", "a_b_2", "attribute", "gid"]);
        let a = Attributes {
            fields: fields(&["p", "q", "r"]),
            values: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        };
        let s = a.select(&[2, 0]);
        assert_eq!(s.values, vec![3.0, 1.0, 6.0, 4.0]);
        assert_eq!((s.points(), s.row(1)), (2, &[6.0, 4.0][..]));
    }

    #[test]
    fn colours_are_found_by_name_with_their_full_scale() {
        let mut f = fields(&["intensity", "Red", "green", "blue"]);
        f[2].ty = AttributeType::U16;
        assert_eq!(
            colour_fields(&f),
            Some(([1, 2, 3], [255.0, 65535.0, 255.0]))
        );
        assert_eq!(colour_fields(&fields(&["red", "green"])), None);
    }
}
