//! Where a command writes, and the single-mesh input check. `--out FILE` picks the format by
//! its extension, which must be one the command writes (anything else is a usage error before
//! any work starts); `--out -` or no `--out` writes to standard output.

use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A resolved output: standard output or a file, and the format to write.
#[derive(Clone, Debug)]
pub struct Output {
    /// `None` for standard output.
    pub path: Option<PathBuf>,
    /// The format: one of the names the command accepted (lower case, no dot).
    pub format: &'static str,
}

impl Output {
    /// Resolves `--out`: `None` or `-` is standard output in `stdout_format`; a file's extension
    /// must be one of `formats`.
    pub fn resolve(
        out: Option<&Path>,
        formats: &[&'static str],
        stdout_format: &'static str,
    ) -> Result<Output> {
        let path = match out {
            None => None,
            Some(p) if p.as_os_str() == "-" => None,
            Some(p) => Some(p.to_path_buf()),
        };
        let Some(p) = path else {
            return Ok(Output {
                path: None,
                format: stdout_format,
            });
        };
        let ext = p
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match formats.iter().find(|f| **f == ext) {
            Some(f) => Ok(Output {
                path: Some(p),
                format: f,
            }),
            None => bail!(
                "{}: this command writes {} (or - for standard output), not {}",
                p.display(),
                formats
                    .iter()
                    .map(|f| format!(".{f}"))
                    .collect::<Vec<_>>()
                    .join(" or "),
                if ext.is_empty() {
                    "a file without an extension".to_string()
                } else {
                    format!(".{ext}")
                }
            ),
        }
    }

    /// Opens it for writing (the file is created or truncated).
    pub fn writer(&self) -> Result<Box<dyn Write>> {
        Ok(match &self.path {
            None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
            Some(p) => Box::new(std::io::BufWriter::new(
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
            )),
        })
    }

    /// Where it goes, for messages.
    pub fn describe(&self) -> String {
        self.path
            .as_ref()
            .map_or("standard output".into(), |p| p.display().to_string())
    }
}

/// Checks that a single-mesh command's input is a file before anything runs: a missing path or
/// a folder is a usage error (exit 2), not a failed mesh.
pub fn check_mesh_input(path: &Path) -> Result<()> {
    let meta = std::fs::metadata(path).with_context(|| path.display().to_string())?;
    if meta.is_dir() {
        bail!(
            "{}: is a folder; this command takes one mesh or curve file (`wdd ingest` takes \
             folders)",
            path.display()
        );
    }
    Ok(())
}
