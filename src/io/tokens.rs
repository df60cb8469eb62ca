//! Whitespace token stream over a `BufRead`, tracking line numbers for error messages.
//! Used for ASCII PLY bodies, where a record may (rarely) span several lines.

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

    /// The next token, or `None` at end of input.
    pub fn next_token(&mut self) -> Result<Option<&str>, Fail> {
        loop {
            let rest = &self.line[self.pos..];
            let trimmed = rest.trim_start();
            if !trimmed.is_empty() {
                let start = self.pos + (rest.len() - trimmed.len());
                let len = trimmed.find(char::is_whitespace).unwrap_or(trimmed.len());
                self.pos = start + len;
                return Ok(Some(&self.line[start..start + len]));
            }
            self.line.clear();
            self.pos = 0;
            if read_line_capped(&mut self.reader, &mut self.line)? == 0 {
                return Ok(None);
            }
            self.line_no += 1;
        }
    }
}
