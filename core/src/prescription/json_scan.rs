//! A scan of JSON text that serde_json has already accepted, keeping the line each value
//! starts on, so that a problem with `cells[i]` can be reported on the line where the
//! element is. Objects and lists are read one member or element at a time, so a huge
//! upload costs no memory beyond its text.

/// Where a JSON value sits in the text: its bytes, and the line it starts on.
#[derive(Debug, Clone, Copy)]
pub(super) struct Span {
    start: usize,
    end: usize,
    pub(super) line: u64,
}

impl Span {
    pub(super) fn raw<'t>(&self, text: &'t [u8]) -> &'t [u8] {
        text.get(self.start..self.end).unwrap_or_default()
    }
}

/// A reading position in JSON text that serde_json has accepted, counting lines as it
/// goes. serde_json tells no positions of the values it reads, so this finds them; it
/// relies on the text being valid JSON only to be right, never to be safe: on any text it
/// stops without panicking.
pub(super) struct Cursor<'t> {
    text: &'t [u8],
    pos: usize,
    line: u64,
}

impl<'t> Cursor<'t> {
    pub(super) fn new(text: &'t [u8]) -> Self {
        Cursor {
            text,
            pos: 0,
            line: 1,
        }
    }

    /// A cursor just inside the bracket that opens `span`.
    fn inside(text: &'t [u8], span: Span) -> Self {
        Cursor {
            text,
            pos: span.start + 1,
            line: span.line,
        }
    }

    fn peek(&self) -> Option<u8> {
        self.text.get(self.pos).copied()
    }

    fn bump(&mut self) {
        if let Some(byte) = self.peek() {
            if byte == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
    }

    pub(super) fn skip_space(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\r' | b'\n')) {
            self.bump();
        }
    }

    /// Skips a string, at its opening quote.
    fn skip_string(&mut self) {
        self.bump();
        while let Some(byte) = self.peek() {
            self.bump();
            match byte {
                b'\\' => self.bump(),
                b'"' => return,
                _ => {}
            }
        }
    }

    /// Skips one value, at its first byte, and answers where it was.
    pub(super) fn skip_value(&mut self) -> Span {
        let start = self.pos;
        let line = self.line;
        match self.peek() {
            Some(b'"') => self.skip_string(),
            Some(b'{' | b'[') => {
                let mut depth = 0usize;
                while let Some(byte) = self.peek() {
                    match byte {
                        b'"' => {
                            self.skip_string();
                            continue;
                        }
                        b'{' | b'[' => depth += 1,
                        b'}' | b']' => {
                            depth = depth.saturating_sub(1);
                            if depth == 0 {
                                self.bump();
                                break;
                            }
                        }
                        _ => {}
                    }
                    self.bump();
                }
            }
            _ => {
                while let Some(byte) = self.peek() {
                    if matches!(byte, b',' | b'}' | b']' | b' ' | b'\t' | b'\r' | b'\n') {
                        break;
                    }
                    self.bump();
                }
            }
        }
        Span {
            start,
            end: self.pos,
            line,
        }
    }
}

/// One `"key": value` of a JSON object.
pub(super) struct Member {
    pub(super) key: String,
    /// The line of the key.
    pub(super) line: u64,
    pub(super) value: Span,
}

/// The members of a JSON object, in the order of the text, read one at a time so that a
/// huge object costs no memory.
pub(super) struct Members<'t> {
    cursor: Cursor<'t>,
}

impl<'t> Members<'t> {
    /// The members of the value at `span`, if it is an object.
    pub(super) fn of(text: &'t [u8], span: Span) -> Option<Self> {
        (text.get(span.start) == Some(&b'{')).then(|| Members {
            cursor: Cursor::inside(text, span),
        })
    }
}

impl Iterator for Members<'_> {
    type Item = Member;

    fn next(&mut self) -> Option<Member> {
        let c = &mut self.cursor;
        c.skip_space();
        if c.peek() == Some(b',') {
            c.bump();
            c.skip_space();
        }
        if c.peek() != Some(b'"') {
            return None;
        }
        let key = c.skip_value();
        let raw = key.raw(c.text);
        // The key was accepted by serde_json, so this decodes; the fallback only keeps
        // the scan total.
        let name = serde_json::from_slice::<String>(raw)
            .unwrap_or_else(|_| String::from_utf8_lossy(raw).into_owned());
        c.skip_space();
        if c.peek() != Some(b':') {
            return None;
        }
        c.bump();
        c.skip_space();
        let value = c.skip_value();
        (value.start < value.end).then_some(Member {
            key: name,
            line: key.line,
            value,
        })
    }
}

/// The elements of a JSON list, in order, read one at a time.
pub(super) struct Elements<'t> {
    cursor: Cursor<'t>,
}

impl<'t> Elements<'t> {
    /// The elements of the value at `span`, if it is a list.
    pub(super) fn of(text: &'t [u8], span: Span) -> Option<Self> {
        (text.get(span.start) == Some(&b'[')).then(|| Elements {
            cursor: Cursor::inside(text, span),
        })
    }
}

impl Iterator for Elements<'_> {
    type Item = Span;

    fn next(&mut self) -> Option<Span> {
        let c = &mut self.cursor;
        c.skip_space();
        if c.peek() == Some(b',') {
            c.bump();
            c.skip_space();
        }
        if matches!(c.peek(), None | Some(b']')) {
            return None;
        }
        let value = c.skip_value();
        (value.start < value.end).then_some(value)
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, grid};
    use super::super::{parse_csv, parse_json};
    use proptest::prelude::*;

    proptest! {
        /// Valid JSON with one byte changed or cut short: the scan must stay total on
        /// whatever serde_json lets through.
        #[test]
        fn mutated_json_never_panics(at in any::<prop::sample::Index>(), byte in any::<u8>(), cut: bool) {
            let g = grid(3, 2);
            let mut text = br#"{"unit":"kg/ha", "default_rate":1.5e1, "cells":[{"m":1,"n":2,"rate":3},{"m":2,"n":1,"rate":0}, [], "x\"y"], "z":{"a":[1,{"b":null}]}}"#.to_vec();
            let i = at.index(text.len());
            if cut { text.truncate(i) } else { text[i] = byte }
            let _ = parse_json(&g, &text, MAX);
            let _ = parse_csv(&g, &text, "kg/ha", 0.0, MAX);
        }
    }
}
