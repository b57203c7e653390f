//! Mesh writers (OFF, OBJ, PLY ASCII and binary little-endian), used by the demo and the tests.

use super::{Format, Mesh};
use std::io::{self, Write};
use std::path::Path;

/// PLY encodings [`write_ply`] can produce.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
}

/// Writes OFF text. Coordinates use Rust's shortest round-trip formatting, so reading back
/// gives the same `f64` values.
pub fn write_off(mesh: &Mesh, w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "OFF")?;
    writeln!(w, "{} {} 0", mesh.vertices.len(), mesh.faces.len())?;
    for v in &mesh.vertices {
        writeln!(w, "{:?} {:?} {:?}", v[0], v[1], v[2])?;
    }
    for f in &mesh.faces {
        writeln!(w, "3 {} {} {}", f[0], f[1], f[2])?;
    }
    Ok(())
}

/// Writes OBJ text (1-based indices).
pub fn write_obj(mesh: &Mesh, w: &mut impl Write) -> io::Result<()> {
    for v in &mesh.vertices {
        writeln!(w, "v {:?} {:?} {:?}", v[0], v[1], v[2])?;
    }
    for f in &mesh.faces {
        writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
    }
    Ok(())
}

/// Writes PLY with double coordinates and `uchar`/`int` face lists.
pub fn write_ply(mesh: &Mesh, enc: PlyEncoding, w: &mut impl Write) -> io::Result<()> {
    let fmt = match enc {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
    };
    write!(
        w,
        "ply\nformat {fmt} 1.0\ncomment written by wdd\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.faces.len()
    )?;
    match enc {
        PlyEncoding::Ascii => {
            for v in &mesh.vertices {
                writeln!(w, "{:?} {:?} {:?}", v[0], v[1], v[2])?;
            }
            for f in &mesh.faces {
                writeln!(w, "3 {} {} {}", f[0], f[1], f[2])?;
            }
        }
        PlyEncoding::BinaryLittleEndian => {
            for v in &mesh.vertices {
                for c in v {
                    w.write_all(&c.to_le_bytes())?;
                }
            }
            for f in &mesh.faces {
                w.write_all(&[3u8])?;
                for &i in f {
                    w.write_all(&(i as i32).to_le_bytes())?;
                }
            }
        }
    }
    Ok(())
}

/// Writes the vertices as a point cloud, one `x y z` line each (shortest round-trip decimals);
/// faces are not written.
pub fn write_xyz(mesh: &Mesh, w: &mut impl Write) -> io::Result<()> {
    for v in &mesh.vertices {
        writeln!(w, "{} {} {}", v[0], v[1], v[2])?;
    }
    Ok(())
}

/// Writes a mesh to `path` in the format its extension names (PLY as binary little-endian).
pub fn save(mesh: &Mesh, path: &Path) -> io::Result<()> {
    let mut w = io::BufWriter::new(std::fs::File::create(path)?);
    match Format::from_path(path) {
        Some(Format::Off) => write_off(mesh, &mut w)?,
        Some(Format::Obj) => write_obj(mesh, &mut w)?,
        Some(Format::Ply) => write_ply(mesh, PlyEncoding::BinaryLittleEndian, &mut w)?,
        Some(Format::Xyz) => write_xyz(mesh, &mut w)?,
        None => {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("unknown mesh extension: {}", path.display()),
            ))
        }
    }
    w.flush()
}
