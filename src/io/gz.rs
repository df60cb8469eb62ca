//! gzip-compressed inputs: decompressed on the fly (`flate2`, multi-member streams), the inner
//! format chosen from the decompressed content and the name without `.gz`.

use flate2::bufread::MultiGzDecoder;
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};

/// A decoder failure, carried inside an `io::Error` so that it is reported as a content
/// problem of the file (`FormatError::Gzip`), not as an I/O failure or non-UTF-8 text.
#[derive(Debug)]
pub(crate) struct GzCorrupt(pub(crate) String);

impl std::fmt::Display for GzCorrupt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for GzCorrupt {}

/// The decompressed bytes of a gzip stream.
pub(crate) struct GzRead<R>(MultiGzDecoder<R>);

impl<R: BufRead> GzRead<R> {
    pub(crate) fn new(r: R) -> Self {
        GzRead(MultiGzDecoder::new(r))
    }
}

impl<R: BufRead> Read for GzRead<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.0.read(buf).map_err(|e| {
            let msg = if e.kind() == std::io::ErrorKind::UnexpectedEof {
                "the stream ends early (truncated file)".to_string()
            } else {
                e.to_string()
            };
            std::io::Error::other(GzCorrupt(msg))
        })
    }
}

/// `a.ply.gz` → `a.ply`; a name without `.gz`/`.gzip` is kept (the content decides).
pub(crate) fn inner_name(path: &Path) -> PathBuf {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("gz" | "gzip") => path.with_extension(""),
        _ => path.to_path_buf(),
    }
}
