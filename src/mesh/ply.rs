//! PLY reader: ASCII, binary little-endian and binary big-endian; `vertex` (x, y, z) and `face`
//! (`vertex_indices` or `vertex_index` list) elements, other elements and properties skipped.

use super::off::{parse_f64, perr};
use super::{check_claim, fan, MeshErrorKind, RawMesh};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str, line: usize) -> Result<Scalar, MeshErrorKind> {
        Ok(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return Err(perr(line, format!("unknown PLY type {s:?}"))),
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Le,
    Be,
}

/// Reads values from the body, ASCII tokens or binary.
struct Body<'a> {
    data: &'a [u8],
    pos: usize,
    enc: Encoding,
    line: usize,
}

impl Body<'_> {
    fn truncated(&self, what: &'static str, expected: u64, found: u64) -> MeshErrorKind {
        MeshErrorKind::Truncated {
            what,
            expected,
            found,
        }
    }
    /// Next value as f64; `None` at end of data.
    fn value(&mut self, t: Scalar) -> Result<Option<f64>, MeshErrorKind> {
        match self.enc {
            Encoding::Ascii => {
                while self.pos < self.data.len() && self.data[self.pos].is_ascii_whitespace() {
                    if self.data[self.pos] == b'\n' {
                        self.line += 1;
                    }
                    self.pos += 1;
                }
                if self.pos >= self.data.len() {
                    return Ok(None);
                }
                let start = self.pos;
                while self.pos < self.data.len() && !self.data[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                let tok = std::str::from_utf8(&self.data[start..self.pos])
                    .map_err(|_| perr(self.line, "non-UTF-8 bytes in ASCII PLY data"))?;
                parse_f64(tok, self.line).map(Some)
            }
            Encoding::Le | Encoding::Be => {
                let n = t.size();
                if self.pos + n > self.data.len() {
                    return Ok(None);
                }
                let mut b = [0u8; 8];
                b[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
                if self.enc == Encoding::Be {
                    b[..n].reverse();
                }
                self.pos += n;
                Ok(Some(match t {
                    Scalar::I8 => b[0] as i8 as f64,
                    Scalar::U8 => b[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(b),
                }))
            }
        }
    }
}

fn as_index(v: f64, line: usize) -> Result<u64, MeshErrorKind> {
    if v < 0.0 || v.fract() != 0.0 || !v.is_finite() {
        return Err(perr(line, format!("invalid vertex index {v}")));
    }
    Ok(v as u64)
}

pub(crate) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    let file_bytes = bytes.len() as u64;
    // Header: lines up to "end_header".
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut enc = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut first = true;
    loop {
        if pos >= bytes.len() {
            return Err(perr(line_no, "PLY header has no end_header"));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |p| pos + p);
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| perr(line_no + 1, "non-UTF-8 bytes in PLY header"))?
            .trim();
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        let toks: Vec<&str> = line.split_whitespace().collect();
        if first {
            if toks.first() != Some(&"ply") {
                return Err(perr(line_no, "missing 'ply' magic"));
            }
            first = false;
            continue;
        }
        match toks.first().copied() {
            Some("format") => {
                enc = Some(match toks.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Le,
                    Some("binary_big_endian") => Encoding::Be,
                    other => return Err(perr(line_no, format!("unknown PLY format {other:?}"))),
                })
            }
            Some("element") => {
                if toks.len() != 3 {
                    return Err(perr(line_no, "element line needs a name and a count"));
                }
                let count = toks[2]
                    .parse::<u64>()
                    .map_err(|_| perr(line_no, format!("bad element count {:?}", toks[2])))?;
                elements.push(Element {
                    name: toks[1].to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| perr(line_no, "property before any element"))?;
                let p = if toks.get(1) == Some(&"list") {
                    if toks.len() != 5 {
                        return Err(perr(line_no, "list property needs two types and a name"));
                    }
                    Property::List(
                        toks[4].to_string(),
                        Scalar::parse(toks[2], line_no)?,
                        Scalar::parse(toks[3], line_no)?,
                    )
                } else {
                    if toks.len() != 3 {
                        return Err(perr(line_no, "property needs a type and a name"));
                    }
                    Property::Scalar(toks[2].to_string(), Scalar::parse(toks[1], line_no)?)
                };
                el.props.push(p);
            }
            Some("end_header") => break,
            Some("comment") | Some("obj_info") | None => {}
            Some(other) => {
                return Err(perr(
                    line_no,
                    format!("unknown PLY header keyword {other:?}"),
                ))
            }
        }
    }
    let enc = enc.ok_or_else(|| perr(line_no, "PLY header has no format line"))?;
    // Bound every count by the bytes left before allocating anything.
    let left = (bytes.len() - pos) as u64;
    let mut need: u64 = 0;
    for el in &elements {
        let min_bytes: u64 = el
            .props
            .iter()
            .map(|p| match (enc, p) {
                (Encoding::Ascii, _) => 2,
                (_, Property::Scalar(_, t)) => t.size() as u64,
                (_, Property::List(_, c, _)) => c.size() as u64,
            })
            .sum::<u64>()
            .max(1);
        let what = match el.name.as_str() {
            "vertex" => "vertices",
            "face" => "faces",
            _ => "elements",
        };
        check_claim(what, el.count, min_bytes, left, file_bytes)?;
        need = need.saturating_add(el.count.saturating_mul(min_bytes));
    }
    if need > left + 1 {
        return Err(MeshErrorKind::HeaderTooLarge {
            what: "elements",
            claimed: elements.iter().map(|e| e.count).sum(),
            max: left,
            file_bytes,
        });
    }
    let mut body = Body {
        data: bytes,
        pos,
        enc,
        line: line_no + 1,
    };
    let mut raw = RawMesh::default();
    let mut poly: Vec<u64> = Vec::new();
    let mut saw_vertex = false;
    for el in &elements {
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let (what, what_s) = if is_vertex {
            ("vertices", "vertex")
        } else if is_face {
            ("faces", "face")
        } else {
            ("elements", "element")
        };
        let xyz: [Option<usize>; 3] = ["x", "y", "z"].map(|n| {
            el.props
                .iter()
                .position(|p| matches!(p, Property::Scalar(name, _) if name == n))
        });
        let idx_prop = el.props.iter().position(|p| {
            matches!(p, Property::List(name, _, _) if name == "vertex_indices" || name == "vertex_index")
        });
        if is_vertex {
            if xyz.iter().any(|p| p.is_none()) {
                return Err(perr(0, "vertex element lacks x, y or z"));
            }
            saw_vertex = true;
            raw.vertices.reserve(el.count as usize);
        }
        if is_face {
            if idx_prop.is_none() {
                return Err(perr(0, "face element lacks a vertex_indices list"));
            }
            raw.faces.reserve(el.count as usize);
        }
        for i in 0..el.count {
            let mut v = [0.0; 3];
            for (pi, p) in el.props.iter().enumerate() {
                match p {
                    Property::Scalar(_, t) => {
                        let x = body
                            .value(*t)?
                            .ok_or_else(|| body.truncated(what, el.count, i))?;
                        if is_vertex {
                            for (c, slot) in xyz.iter().enumerate() {
                                if *slot == Some(pi) {
                                    v[c] = x;
                                }
                            }
                        }
                    }
                    Property::List(_, ct, it) => {
                        let n = body
                            .value(*ct)?
                            .ok_or_else(|| body.truncated(what, el.count, i))?;
                        let n = as_index(n, body.line)?;
                        // A list cannot be longer than the bytes left.
                        let rest = (bytes.len() - body.pos) as u64;
                        let min_item = if enc == Encoding::Ascii {
                            2
                        } else {
                            it.size() as u64
                        };
                        if n.saturating_mul(min_item) > rest + 1 {
                            return Err(body.truncated(what, el.count, i));
                        }
                        let take = is_face && Some(pi) == idx_prop;
                        if take {
                            poly.clear();
                        }
                        for _ in 0..n {
                            let x = body
                                .value(*it)?
                                .ok_or_else(|| body.truncated(what, el.count, i))?;
                            if take {
                                poly.push(as_index(x, body.line)?);
                            }
                        }
                        if take {
                            if n < 3 {
                                return Err(perr(
                                    body.line,
                                    format!("{what_s} {i} is a polygon with {n} vertices"),
                                ));
                            }
                            raw.polygons += 1;
                            fan(&poly, &mut raw.faces);
                        }
                    }
                }
            }
            if is_vertex {
                raw.vertices.push(v);
            }
        }
    }
    if !saw_vertex {
        return Err(perr(0, "PLY file has no vertex element"));
    }
    raw.file_vertices = raw.vertices.len();
    // No face element, or an empty one (MeshLab writes `element face 0` for clouds): points.
    raw.points = raw.polygons == 0 && !elements.iter().any(|e| e.name == "face" && e.count > 0);
    Ok(raw)
}
