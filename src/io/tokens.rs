//! Whitespace token stream over a `BufRead`, tracking line numbers for error messages.
//! Used for ASCII PLY bodies, where a record may (rarely) span several lines.

use std::io::BufRead;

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
    pub fn next_token(&mut self) -> std::io::Result<Option<&str>> {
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
            if self.reader.read_line(&mut self.line)? == 0 {
                return Ok(None);
            }
            self.line_no += 1;
        }
    }
}
