//! OBJ reader through `tobj`, with groups and materials ignored so that one file is one surface.

use super::{fan, MeshErrorKind, RawMesh};
use std::io::BufReader;

/// The 1-based number of the first `v` or `f` line that does not parse (tobj's errors name no
/// line): a vertex needs three numbers, a face at least three non-zero integer indices.
fn first_bad_line(bytes: &[u8]) -> Option<usize> {
    let text = String::from_utf8_lossy(bytes);
    text.lines()
        .position(|line| {
            let mut tokens = line.split_whitespace();
            match tokens.next() {
                Some("v") => tokens.take(3).filter(|t| t.parse::<f64>().is_ok()).count() < 3,
                Some("f") => {
                    let corners: Vec<&str> = tokens.collect();
                    corners.len() < 3
                        || corners.iter().any(|c| {
                            let index = c.split('/').next().unwrap_or("");
                            index.parse::<i64>().map_or(true, |i| i == 0)
                        })
                }
                _ => false,
            }
        })
        .map(|i| i + 1)
}

pub(crate) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    // tobj splits a file into models at `o`, `g` and `usemtl` lines and renumbers vertices per
    // model, which would cut one surface into several components. Those lines carry nothing
    // geometric, so drop them (and material libraries) before parsing. Texture coordinates and
    // normals are dropped too, with the `/vt/vn` parts of face corners: wdd needs positions
    // only, and tobj panics on some mixes of corners with and without them (found by fuzzing).
    let mut filtered = Vec::with_capacity(bytes.len());
    let mut file_vertices = 0usize;
    for line in bytes.split(|&b| b == b'\n') {
        let t = line.trim_ascii_start();
        let keyword = t.split(|b| b.is_ascii_whitespace()).next().unwrap_or(b"");
        match keyword {
            b"o" | b"g" | b"usemtl" | b"mtllib" | b"s" | b"vt" | b"vn" | b"vp" => continue,
            b"v" => file_vertices += 1,
            b"f" => {
                filtered.push(b'f');
                for corner in t[1..]
                    .split(|b| b.is_ascii_whitespace())
                    .filter(|c| !c.is_empty())
                {
                    let position = corner.split(|&b| b == b'/').next().unwrap_or(b"");
                    filtered.push(b' ');
                    filtered.extend_from_slice(position);
                }
                filtered.push(b'\n');
                continue;
            }
            _ => {}
        }
        filtered.extend_from_slice(line);
        filtered.push(b'\n');
    }
    let opts = tobj::LoadOptions {
        single_index: false,
        triangulate: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // A panic inside tobj on input it does not expect becomes a parse error, not a crash.
    let loaded = std::panic::catch_unwind(|| {
        tobj::load_obj_buf(&mut BufReader::new(&filtered[..]), &opts, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
    })
    .map_err(|_| MeshErrorKind::Parse {
        line: 0,
        msg: "OBJ: the parser failed on this input".into(),
    })?;
    let (models, _) = loaded.map_err(|e| MeshErrorKind::Parse {
        line: first_bad_line(bytes).unwrap_or(0),
        msg: format!("OBJ: {e}"),
    })?;
    let mut raw = RawMesh {
        file_vertices,
        ..Default::default()
    };
    for m in models {
        let mesh = m.mesh;
        let base = raw.vertices.len() as u64;
        if mesh.positions.len() % 3 != 0 {
            return Err(MeshErrorKind::Parse {
                line: 0,
                msg: "OBJ: position array is not a multiple of 3".into(),
            });
        }
        raw.vertices
            .extend(mesh.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        let idx: Vec<u64> = mesh.indices.iter().map(|&i| base + i as u64).collect();
        if mesh.face_arities.is_empty() {
            raw.polygons += idx.len() / 3;
            for t in idx.chunks_exact(3) {
                raw.faces.push([t[0], t[1], t[2]]);
            }
        } else {
            let mut at = 0usize;
            for &a in &mesh.face_arities {
                let a = a as usize;
                let poly = idx.get(at..at + a).ok_or_else(|| MeshErrorKind::Parse {
                    line: 0,
                    msg: "OBJ: face arities exceed the index list".into(),
                })?;
                raw.polygons += 1;
                fan(poly, &mut raw.faces);
                at += a;
            }
        }
    }
    Ok(raw)
}
