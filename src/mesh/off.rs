//! OFF reader: `OFF` (or `COFF`, `NOFF`, ...) header, counts, one vertex and one polygon per line.

use super::{check_claim, fan, MeshErrorKind, RawMesh};

/// Lines of a text file with 1-based numbers, comments (`#`) and blank lines removed.
pub(crate) struct Lines<'a> {
    text: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    pub(crate) fn new(text: &'a [u8]) -> Self {
        Lines {
            text,
            pos: 0,
            line: 0,
        }
    }
    /// Bytes not yet consumed.
    pub(crate) fn remaining(&self) -> usize {
        self.text.len() - self.pos
    }
    /// The next non-empty line (comment stripped) and its number.
    pub(crate) fn next_content(&mut self) -> Option<(usize, &'a str)> {
        while self.pos < self.text.len() {
            let start = self.pos;
            let end = self.text[start..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(self.text.len(), |p| start + p);
            self.pos = (end + 1).min(self.text.len());
            self.line += 1;
            let raw = &self.text[start..end];
            let raw = match raw.iter().position(|&b| b == b'#') {
                Some(p) => &raw[..p],
                None => raw,
            };
            let line = std::str::from_utf8(raw).map_or("\u{FFFD}", str::trim);
            if !line.is_empty() {
                return Some((self.line, line));
            }
        }
        None
    }
}

pub(crate) fn perr(line: usize, msg: impl Into<String>) -> MeshErrorKind {
    MeshErrorKind::Parse {
        line,
        msg: msg.into(),
    }
}

pub(crate) fn parse_f64(tok: &str, line: usize) -> Result<f64, MeshErrorKind> {
    tok.parse::<f64>()
        .map_err(|_| perr(line, format!("expected a number, found {tok:?}")))
}

pub(crate) fn parse_u64(tok: &str, line: usize) -> Result<u64, MeshErrorKind> {
    tok.parse::<u64>().map_err(|_| {
        perr(
            line,
            format!("expected a non-negative integer, found {tok:?}"),
        )
    })
}

pub(crate) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    let file_bytes = bytes.len() as u64;
    let mut lines = Lines::new(bytes);
    let (ln, first) = lines.next_content().ok_or_else(|| perr(0, "empty file"))?;
    let mut toks = first.split_whitespace();
    let magic = toks.next().unwrap_or("");
    if !magic.ends_with("OFF") {
        return Err(perr(ln, format!("expected an OFF header, found {magic:?}")));
    }
    if magic.contains("ST") || magic.contains('4') || magic.starts_with('n') {
        return Err(perr(ln, format!("unsupported OFF variant {magic:?}")));
    }
    let mut counts: Vec<&str> = toks.collect();
    if counts.first() == Some(&"BINARY") {
        return Err(perr(ln, "binary OFF is not supported"));
    }
    let mut count_line = ln;
    if counts.is_empty() {
        let (l, c) = lines
            .next_content()
            .ok_or_else(|| perr(ln, "missing vertex/face counts"))?;
        counts = c.split_whitespace().collect();
        count_line = l;
    }
    if counts.len() < 2 {
        return Err(perr(count_line, "expected vertex and face counts"));
    }
    let nv = parse_u64(counts[0], count_line)?;
    let nf = parse_u64(counts[1], count_line)?;
    let left = lines.remaining() as u64;
    // A vertex line holds at least "x y z" plus a separator (6 bytes); a face "3 a b c" (8).
    check_claim("vertices", nv, 6, left, file_bytes)?;
    check_claim("faces", nf, 8, left, file_bytes)?;
    check_claim("vertices and faces", nv + nf, 6, left, file_bytes)?;
    if nv * 6 + nf * 8 > left + 1 {
        return Err(MeshErrorKind::HeaderTooLarge {
            what: "vertices and faces",
            claimed: nv + nf,
            max: (left + 1) / 6,
            file_bytes,
        });
    }
    let mut vertices = Vec::with_capacity(nv as usize);
    for i in 0..nv {
        let (l, s) = lines.next_content().ok_or(MeshErrorKind::Truncated {
            what: "vertices",
            expected: nv,
            found: i,
        })?;
        let mut t = s.split_whitespace();
        let mut v = [0.0; 3];
        for c in &mut v {
            let tok = t
                .next()
                .ok_or_else(|| perr(l, "vertex line has fewer than 3 coordinates"))?;
            *c = parse_f64(tok, l)?;
        }
        vertices.push(v);
    }
    let mut faces = Vec::with_capacity(nf as usize);
    let mut poly = Vec::new();
    for i in 0..nf {
        let (l, s) = lines.next_content().ok_or(MeshErrorKind::Truncated {
            what: "faces",
            expected: nf,
            found: i,
        })?;
        let mut t = s.split_whitespace();
        let n = parse_u64(t.next().unwrap_or(""), l)?;
        if n < 3 {
            return Err(perr(l, format!("polygon with {n} vertices")));
        }
        poly.clear();
        for _ in 0..n {
            let tok = t
                .next()
                .ok_or_else(|| perr(l, format!("polygon announces {n} indices")))?;
            poly.push(parse_u64(tok, l)?);
        }
        fan(&poly, &mut faces);
    }
    Ok(RawMesh {
        file_vertices: vertices.len(),
        vertices,
        faces,
        polygons: nf as usize,
        points: false,
    })
}
