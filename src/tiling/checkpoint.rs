//! What `--resume` needs to continue a killed run exactly: per detected tile its candidates
//! (global indices, in detection order, with the coordinates of their vertices), per finalised
//! tile its faces, fragments, exact vertex coordinates, fragment operations and the triangles it
//! handed on. Binary little-endian files, each written atomically and sealed with a BLAKE3
//! checksum of its contents; a record whose checksum or structure is wrong does not decode and
//! is treated as absent (the work is redone).

use super::fragments::FragOp;
use crate::mesh::complete::HOLE_FILLING;
use crate::mesh::{Candidate, FaceSources, SoupTriangle};
use std::io;

const DETECTED_MAGIC: &[u8; 8] = b"CMDET\x00\x03\x00";
const FINAL_MAGIC: &[u8; 8] = b"CMFIN\x00\x05\x00";
const CHECKSUM_BYTES: usize = 32;

pub(super) fn invalid(what: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("checkpoint {what}"))
}

/// The record's bytes followed by their BLAKE3 checksum.
pub(super) fn seal(mut body: Vec<u8>) -> Vec<u8> {
    let sum = blake3::hash(&body);
    body.extend_from_slice(sum.as_bytes());
    body
}

/// The record's bytes, once its checksum matches.
pub(super) fn unseal(b: &[u8]) -> io::Result<&[u8]> {
    let Some(split) = b.len().checked_sub(CHECKSUM_BYTES) else {
        return Err(invalid("truncated"));
    };
    let (body, sum) = b.split_at(split);
    if blake3::hash(body).as_bytes() != sum {
        return Err(invalid("checksum mismatch"));
    }
    Ok(body)
}

/// Coordinates strictly ascending by global index, so lookups by index are well defined.
fn check_ascending(coords: &[(u32, [f64; 3])]) -> io::Result<()> {
    if coords.windows(2).all(|w| w[0].0 < w[1].0) {
        Ok(())
    } else {
        Err(invalid("vertices out of order"))
    }
}

/// Every vertex of `tris` has coordinates in `coords` (sorted).
fn check_covered<'a>(
    mut tris: impl Iterator<Item = &'a [u32; 3]>,
    coords: &[(u32, [f64; 3])],
) -> io::Result<()> {
    let known = |v: &u32| coords.binary_search_by_key(v, |c| c.0).is_ok();
    if tris.all(|t| t.iter().all(known)) {
        Ok(())
    } else {
        Err(invalid("face vertex without coordinates"))
    }
}

/// The detection of one tile.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DetectedTile {
    /// Usable points the tile owns.
    pub owned: usize,
    /// Candidates in global indices, in detection order.
    pub cands: Vec<Candidate>,
    /// `(global index, coordinates)` of every candidate vertex, ascending.
    pub coords: Vec<(u32, [f64; 3])>,
}

/// A triangle a finalised tile handed on to a later tile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carried {
    pub dest: u32,
    pub tri: SoupTriangle,
    pub coords: [[f64; 3]; 3],
}

/// The finalisation of one tile.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FinalRecord {
    pub faces: Vec<[u32; 3]>,
    pub frags: Vec<u32>,
    pub vertices: Vec<(u32, [f64; 3])>,
    pub ops: Vec<FragOp>,
    pub carried: Vec<Carried>,
    /// The source of each face (`crate::mesh::complete`'s tags: the viewer colours by them,
    /// `-v` counts them, resumed tiles included).
    pub tags: Vec<u8>,
}

pub(super) struct Enc(pub(super) Vec<u8>);

/// Encoded size of one [`Carried`].
pub(super) const CARRIED_BYTES: usize = 96;

impl Enc {
    pub(super) fn carried(&mut self, c: &Carried) {
        self.u32(c.dest);
        c.tri.key.iter().for_each(|&v| self.u32(v));
        self.u32(c.tri.votes as u32);
        self.f32(c.tri.confidence);
        c.coords.iter().for_each(|&p| self.p3(p));
    }
    pub(super) fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub(super) fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub(super) fn f32(&mut self, x: f32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub(super) fn f64(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub(super) fn p3(&mut self, p: [f64; 3]) {
        p.iter().for_each(|&c| self.f64(c));
    }
    pub(super) fn coords(&mut self, v: &[(u32, [f64; 3])]) {
        self.u64(v.len() as u64);
        for &(g, p) in v {
            self.u32(g);
            self.p3(p);
        }
    }
}

pub(super) struct Dec<'a>(pub(super) &'a [u8]);

impl Dec<'_> {
    pub(super) fn carried(&mut self) -> io::Result<Carried> {
        let dest = self.u32()?;
        let key = self.tri()?;
        let votes = self.u32()?.min(3) as u8;
        let confidence = self.f32()?;
        let coords = [self.p3()?, self.p3()?, self.p3()?];
        Ok(Carried {
            dest,
            tri: SoupTriangle {
                key,
                votes,
                confidence,
            },
            coords,
        })
    }
    pub(super) fn take(&mut self, n: usize) -> io::Result<&[u8]> {
        if self.0.len() < n {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "checkpoint truncated",
            ));
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Ok(a)
    }
    pub(super) fn u32(&mut self) -> io::Result<u32> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    pub(super) fn u64(&mut self) -> io::Result<u64> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    pub(super) fn f32(&mut self) -> io::Result<f32> {
        Ok(f32::from_bits(self.u32()?))
    }
    pub(super) fn f64(&mut self) -> io::Result<f64> {
        Ok(f64::from_bits(self.u64()?))
    }
    pub(super) fn p3(&mut self) -> io::Result<[f64; 3]> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }
    /// A count whose records of `size` bytes must fit in what is left.
    pub(super) fn count(&mut self, size: usize) -> io::Result<usize> {
        let n = self.u64()? as usize;
        if n.checked_mul(size).is_none_or(|b| b > self.0.len()) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "checkpoint count",
            ));
        }
        Ok(n)
    }
    pub(super) fn coords(&mut self) -> io::Result<Vec<(u32, [f64; 3])>> {
        let n = self.count(28)?;
        (0..n).map(|_| Ok((self.u32()?, self.p3()?))).collect()
    }
    pub(super) fn tri(&mut self) -> io::Result<[u32; 3]> {
        Ok([self.u32()?, self.u32()?, self.u32()?])
    }
    pub(super) fn magic(&mut self, m: &[u8; 8]) -> io::Result<()> {
        if self.take(8)? != m {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "not a checkpoint",
            ));
        }
        Ok(())
    }
}

impl DetectedTile {
    pub fn encode(&self) -> Vec<u8> {
        let mut e = Enc(DETECTED_MAGIC.to_vec());
        e.u64(self.owned as u64);
        e.u64(self.cands.len() as u64);
        for c in &self.cands {
            c.tri.iter().for_each(|&v| e.u32(v));
            e.f32(c.confidence);
        }
        e.coords(&self.coords);
        seal(e.0)
    }

    pub fn decode(b: &[u8]) -> io::Result<DetectedTile> {
        let mut d = Dec(unseal(b)?);
        d.magic(DETECTED_MAGIC)?;
        let owned = d.u64()? as usize;
        let n = d.count(16)?;
        let cands: Vec<Candidate> = (0..n)
            .map(|_| {
                Ok(Candidate {
                    tri: d.tri()?,
                    confidence: d.f32()?,
                })
            })
            .collect::<io::Result<_>>()?;
        let coords = d.coords()?;
        if !d.0.is_empty() {
            return Err(invalid("trailing bytes"));
        }
        check_ascending(&coords)?;
        check_covered(cands.iter().map(|c| &c.tri), &coords)?;
        Ok(DetectedTile {
            owned,
            cands,
            coords,
        })
    }
}

impl FinalRecord {
    pub fn encode(&self) -> Vec<u8> {
        assert_eq!(self.tags.len(), self.faces.len(), "one source per face");
        let mut e = Enc(FINAL_MAGIC.to_vec());
        e.u64(self.faces.len() as u64);
        for ((f, &fr), &tag) in self.faces.iter().zip(&self.frags).zip(&self.tags) {
            f.iter().for_each(|&v| e.u32(v));
            e.u32(fr);
            e.u32(tag as u32);
        }
        e.coords(&self.vertices);
        e.u64(self.ops.len() as u64);
        for op in &self.ops {
            match *op {
                FragOp::Add => e.u32(0),
                FragOp::Union(a, b, flip) => {
                    e.u32(1 + flip as u32);
                    e.u32(a);
                    e.u32(b);
                }
                FragOp::Volume(f, v) => {
                    e.u32(3);
                    e.u32(f);
                    e.f64(v);
                }
            }
        }
        e.u64(self.carried.len() as u64);
        self.carried.iter().for_each(|c| e.carried(c));
        seal(e.0)
    }

    pub fn decode(b: &[u8]) -> io::Result<FinalRecord> {
        let bad = || invalid("record");
        let mut d = Dec(unseal(b)?);
        d.magic(FINAL_MAGIC)?;
        let n = d.count(20)?;
        let mut faces = Vec::with_capacity(n);
        let mut frags = Vec::with_capacity(n);
        let mut tags = Vec::with_capacity(n);
        for _ in 0..n {
            faces.push(d.tri()?);
            frags.push(d.u32()?);
            tags.push(
                u8::try_from(d.u32()?)
                    .ok()
                    .filter(|&t| t <= HOLE_FILLING)
                    .ok_or_else(bad)?,
            );
        }
        let vertices = d.coords()?;
        let n = d.count(4)?;
        let mut ops = Vec::with_capacity(n);
        for _ in 0..n {
            ops.push(match d.u32()? {
                0 => FragOp::Add,
                t @ (1 | 2) => FragOp::Union(d.u32()?, d.u32()?, t == 2),
                3 => FragOp::Volume(d.u32()?, d.f64()?),
                _ => return Err(bad()),
            });
        }
        let n = d.count(CARRIED_BYTES)?;
        let carried = (0..n)
            .map(|_| d.carried())
            .collect::<io::Result<Vec<_>>>()?;
        if !d.0.is_empty() {
            return Err(bad());
        }
        check_ascending(&vertices)?;
        check_covered(faces.iter(), &vertices)?;
        Ok(FinalRecord {
            faces,
            frags,
            vertices,
            ops,
            carried,
            tags,
        })
    }

    /// How many of the faces came from each source.
    pub fn sources(&self) -> FaceSources {
        let mut s = FaceSources::default();
        self.tags.iter().for_each(|&t| s.count(t));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::complete::{CONFIDENT, GEOMETRIC};

    #[test]
    fn records_round_trip_and_truncation_is_refused() {
        let det = DetectedTile {
            owned: 7,
            cands: vec![Candidate {
                tri: [3, 1, 2],
                confidence: 0.75,
            }],
            coords: vec![
                (1, [0.1, 0.2, 0.3]),
                (2, [1.0, 2.0, 3.0]),
                (3, [-1.0, 0.0, 1e-300]),
            ],
        };
        assert_eq!(DetectedTile::decode(&det.encode()).unwrap(), det);
        let rec = FinalRecord {
            faces: vec![[1, 2, 3]],
            frags: vec![4],
            vertices: det.coords.clone(),
            ops: vec![
                FragOp::Add,
                FragOp::Union(0, 1, true),
                FragOp::Volume(1, -0.5),
            ],
            carried: vec![Carried {
                dest: 9,
                tri: SoupTriangle {
                    key: [1, 2, 3],
                    votes: 2,
                    confidence: 0.5,
                },
                coords: [[0.0; 3], [1.0; 3], [2.0; 3]],
            }],
            tags: vec![GEOMETRIC],
        };
        let b = rec.encode();
        assert_eq!(FinalRecord::decode(&b).unwrap(), rec);
        assert_eq!(rec.sources().geometric, 1);
        for cut in [0, 8, b.len() / 2, b.len() - 1] {
            assert!(FinalRecord::decode(&b[..cut]).is_err(), "cut at {cut}");
        }
        assert!(DetectedTile::decode(&b).is_err(), "wrong kind");
    }

    #[test]
    fn any_flipped_byte_is_refused() {
        let rec = FinalRecord {
            faces: vec![[1, 2, 3]],
            frags: vec![0],
            vertices: vec![(1, [0.0; 3]), (2, [1.0; 3]), (3, [2.0; 3])],
            ops: vec![FragOp::Add],
            carried: vec![],
            tags: vec![CONFIDENT],
        };
        let b = rec.encode();
        for i in 0..b.len() {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(FinalRecord::decode(&c).is_err(), "flip at byte {i}");
        }
    }

    #[test]
    fn sealed_but_inconsistent_records_are_refused() {
        // a face whose vertex has no coordinates (used to panic the engine on resume)
        let rec = FinalRecord {
            faces: vec![[1, 2, 9]],
            frags: vec![0],
            vertices: vec![(1, [0.0; 3]), (2, [1.0; 3])],
            tags: vec![CONFIDENT],
            ..Default::default()
        };
        assert!(FinalRecord::decode(&rec.encode()).is_err());
        // a source tag no stage makes
        let rec = FinalRecord {
            faces: vec![[1, 2, 3]],
            frags: vec![0],
            vertices: vec![(1, [0.0; 3]), (2, [1.0; 3]), (3, [2.0; 3])],
            tags: vec![HOLE_FILLING + 1],
            ..Default::default()
        };
        assert!(FinalRecord::decode(&rec.encode()).is_err());
        let det = DetectedTile {
            owned: 1,
            cands: vec![Candidate {
                tri: [1, 2, 3],
                confidence: 0.9,
            }],
            coords: vec![(2, [0.0; 3]), (1, [1.0; 3]), (3, [2.0; 3])],
        };
        assert!(DetectedTile::decode(&det.encode()).is_err(), "unsorted");
    }
}
