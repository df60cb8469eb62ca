//! Line-structured token reader over a `BufRead`, tracking line numbers for error messages.
//! Used for ASCII PLY bodies (one record per line).

use super::error::FormatError;
use super::Fail;
use std::io::{BufRead, Read};

/// Longest accepted text line; longer ones mean a binary or corrupt file, and capping them
/// keeps such a file from being read into memory as one line.
pub const MAX_LINE: u64 = 1 << 20;

/// Reads one line (with its `\n`) into `buf`, as text; returns 0 at end of input.
pub fn read_line_capped<R: BufRead>(r: &mut R, buf: &mut String) -> Result<usize, Fail> {
    let mut bytes = std::mem::take(buf).into_bytes();
    bytes.clear();
    let n = r.by_ref().take(MAX_LINE).read_until(b'\n', &mut bytes)?;
    if n as u64 == MAX_LINE && bytes.last() != Some(&b'\n') {
        return Err(Fail::Format(FormatError::LineTooLong));
    }
    *buf = String::from_utf8(bytes).map_err(|_| Fail::Format(FormatError::NotText))?;
    Ok(n)
}

/// The lines of an ASCII PLY body, one record per line (as the format defines it), split into
/// whitespace-separated tokens. Keeping to lines is what lets a line with a missing or an
/// extra value be reported where it is, instead of shifting every value after it.
pub struct Tokens<R> {
    reader: R,
    line: String,
    pos: usize,
    line_no: usize,
}

impl<R: BufRead> Tokens<R> {
    /// `first_line` is the number of the line the reader starts at.
    pub fn new(reader: R, first_line: usize) -> Self {
        Tokens {
            reader,
            line: String::new(),
            pos: 0,
            line_no: first_line.saturating_sub(1),
        }
    }

    pub fn line_no(&self) -> usize {
        self.line_no
    }

    /// Moves to the next line that is not blank; false at end of input.
    pub fn next_line(&mut self) -> Result<bool, Fail> {
        loop {
            self.line.clear();
            self.pos = 0;
            if read_line_capped(&mut self.reader, &mut self.line)? == 0 {
                return Ok(false);
            }
            self.line_no += 1;
            if !self.line.trim().is_empty() {
                return Ok(true);
            }
        }
    }

    /// The next token of the current line, or `None` at its end.
    pub fn next_token(&mut self) -> Option<&str> {
        let rest = &self.line[self.pos..];
        let trimmed = rest.trim_start();
        if trimmed.is_empty() {
            self.pos = self.line.len();
            return None;
        }
        let start = self.pos + (rest.len() - trimmed.len());
        let len = trimmed.find(char::is_whitespace).unwrap_or(trimmed.len());
        self.pos = start + len;
        Some(&self.line[start..start + len])
    }
}
