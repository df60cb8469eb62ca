//! The final faces of an out-of-core run on their way to the output: a temporary file next to
//! the output (17 bytes a face: three indices, the winding fragment, the source), written as
//! tiles are finalised, with the tiles' once-used edges for the seam pass (`seam`). The pass
//! reads it back through [`FinalFaces`]; the output and the mesh checks read it with the
//! pass's edits and the final flips applied. Neither the faces nor the points are held whole.

use super::hooks::TileResult;
use super::seam::{FinalFaces, SeamEdits};
use super::seam_boundary::SeamBoundary;
use crate::cleanup::TempGuard;
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::Path;

const RECORD: usize = 17;

/// See the module docs.
pub(crate) struct FacesFile {
    file: tempfile::NamedTempFile,
    _guard: TempGuard,
    w: Option<BufWriter<File>>,
    n: u64,
    pub boundary: SeamBoundary,
}

impl FacesFile {
    /// A new, empty faces file in `dir` (the output's directory: renamed never, removed always).
    pub fn in_dir(dir: &Path) -> io::Result<FacesFile> {
        let (file, guard) = crate::cleanup::track(|| {
            tempfile::Builder::new()
                .prefix(".circmesh-faces-")
                .tempfile_in(dir)
        })?;
        let w = BufWriter::with_capacity(1 << 20, file.as_file().try_clone()?);
        Ok(FacesFile {
            file,
            _guard: guard,
            w: Some(w),
            n: 0,
            boundary: SeamBoundary::default(),
        })
    }

    /// The faces file for `output`, in its directory.
    pub fn next_to(output: &Path) -> io::Result<FacesFile> {
        match output.parent() {
            Some(d) if !d.as_os_str().is_empty() => FacesFile::in_dir(d),
            _ => FacesFile::in_dir(Path::new(".")),
        }
    }

    /// Appends a final tile's faces.
    pub fn push(&mut self, r: &TileResult) -> io::Result<()> {
        let w = self
            .w
            .as_mut()
            .ok_or_else(|| io::Error::other("faces file closed"))?;
        for ((f, fr), tag) in r.faces.iter().zip(r.frags).zip(r.tags) {
            let mut rec = [0u8; RECORD];
            for (k, v) in f.iter().chain([fr]).enumerate() {
                rec[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
            }
            rec[16] = *tag;
            w.write_all(&rec)?;
        }
        self.n += r.faces.len() as u64;
        self.boundary.add_tile(r.tile, r.faces, r.vertices);
        Ok(())
    }

    /// Faces written (before the pass's edits).
    pub fn len(&self) -> u64 {
        self.n
    }

    fn flush(&mut self) -> io::Result<()> {
        if let Some(mut w) = self.w.take() {
            w.flush()?;
        }
        Ok(())
    }

    /// The directory the faces file lies in (scratch space of the same run).
    pub fn dir(&self) -> &Path {
        self.file.path().parent().unwrap_or(Path::new("."))
    }

    /// Calls `f` with every face of the output: the edits applied, each face wound by its
    /// fragment's final flip.
    pub fn for_each_output(
        &mut self,
        edits: &SeamEdits,
        flips: &[bool],
        f: &mut dyn FnMut([u32; 3]) -> io::Result<()>,
    ) -> io::Result<()> {
        edits.scan(self, &mut |t, fr, _| f(wound(t, fr, flips)))
    }
}

/// `t` wound by its fragment's final flip.
pub(crate) fn wound(t: [u32; 3], frag: u32, flips: &[bool]) -> [u32; 3] {
    match flips.get(frag as usize).copied().unwrap_or(false) {
        true => [t[0], t[2], t[1]],
        false => t,
    }
}

impl FinalFaces for FacesFile {
    fn scan(&mut self, f: &mut dyn FnMut([u32; 3], u32, u8) -> io::Result<()>) -> io::Result<()> {
        self.flush()?;
        let mut r = BufReader::with_capacity(1 << 20, File::open(self.file.path())?);
        let mut rec = [0u8; RECORD];
        for _ in 0..self.n {
            r.read_exact(&mut rec)?;
            let w: [u32; 4] = std::array::from_fn(|k| {
                u32::from_le_bytes(rec[4 * k..4 * k + 4].try_into().expect("4 bytes"))
            });
            f([w[0], w[1], w[2]], w[3], rec[16])?;
        }
        Ok(())
    }
}

/// Final faces held in memory (the in-memory tiled route).
#[derive(Debug, Default)]
pub(crate) struct MemoryFaces {
    pub faces: Vec<[u32; 3]>,
    pub frags: Vec<u32>,
    pub tags: Vec<u8>,
    pub boundary: SeamBoundary,
}

impl MemoryFaces {
    pub fn push(&mut self, r: &TileResult) {
        self.faces.extend_from_slice(r.faces);
        self.frags.extend_from_slice(r.frags);
        self.tags.extend_from_slice(r.tags);
        self.boundary.add_tile(r.tile, r.faces, r.vertices);
    }
}

impl FinalFaces for MemoryFaces {
    fn scan(&mut self, f: &mut dyn FnMut([u32; 3], u32, u8) -> io::Result<()>) -> io::Result<()> {
        for ((&t, &fr), &tag) in self.faces.iter().zip(&self.frags).zip(&self.tags) {
            f(t, fr, tag)?;
        }
        Ok(())
    }
}
