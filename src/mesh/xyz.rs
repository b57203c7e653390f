//! Point clouds as text (`.xyz`, `.pts`): one point a line, `x y z` then any further columns
//! (normals, colours, intensity), separated by spaces, tabs or commas. Blank lines and lines
//! starting with `#` or `//` are skipped, and so is a first line holding only a point count
//! (the `.pts` header).

use super::{MeshErrorKind, RawMesh};

/// Parses the points; faces are none, and `points` is set.
pub fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    let text = std::str::from_utf8(bytes).map_err(|e| MeshErrorKind::Parse {
        line: 0,
        msg: format!("not UTF-8 text: {e}"),
    })?;
    let mut raw = RawMesh {
        points: true,
        ..Default::default()
    };
    let mut first = true;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|f| !f.is_empty())
            .collect();
        if std::mem::take(&mut first) && fields.len() == 1 && fields[0].parse::<u64>().is_ok() {
            continue;
        }
        if fields.len() < 3 {
            return Err(MeshErrorKind::Parse {
                line: i + 1,
                msg: format!("expected x y z, found {} field(s)", fields.len()),
            });
        }
        let mut p = [0.0; 3];
        for (c, f) in fields[..3].iter().enumerate() {
            p[c] = f.parse().map_err(|_| MeshErrorKind::Parse {
                line: i + 1,
                msg: format!("{f:?} is not a number"),
            })?;
        }
        raw.vertices.push(p);
    }
    if raw.vertices.len() > u32::MAX as usize {
        return Err(MeshErrorKind::TooManyVertices(raw.vertices.len()));
    }
    raw.file_vertices = raw.vertices.len();
    Ok(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_points_with_headers_comments_and_extra_columns() {
        let raw =
            parse(b"3\n# a comment\n0 0 0 1 0 0\n1.5,2,3\n\n-1\t-2\t-3e-1 255 255 255\n").unwrap();
        assert!(raw.points && raw.faces.is_empty());
        assert_eq!(
            raw.vertices,
            vec![[0.0, 0.0, 0.0], [1.5, 2.0, 3.0], [-1.0, -2.0, -0.3]]
        );
        assert!(matches!(
            parse(b"0 0\n"),
            Err(MeshErrorKind::Parse { line: 1, .. })
        ));
        assert!(matches!(
            parse(b"0 0 0\n1 x 2\n"),
            Err(MeshErrorKind::Parse { line: 2, .. })
        ));
        assert!(matches!(
            parse(b"\xff\xfe"),
            Err(MeshErrorKind::Parse { .. })
        ));
    }
}
