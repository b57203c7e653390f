//! What a collection is: a folder (searched recursively for `.obj`, `.off`, `.ply`, sorted),
//! a manifest CSV (`path` and optional `class` columns, paths relative to the manifest), or a
//! single mesh file. A folder that holds a `classes.csv` (`path,class`) takes its classes.

use crate::mesh::Format;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// One mesh of a collection.
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    /// Where to read it.
    pub file: PathBuf,
    /// Its name in outputs: as written in the manifest, or relative to the input folder.
    pub name: String,
    /// Its class, when known.
    pub class: Option<String>,
}

/// Why a collection could not be listed.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The input does not exist or cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A manifest without a `path` column, or unreadable rows.
    #[error("{path}: {msg}")]
    Manifest {
        /// Manifest.
        path: String,
        /// What is wrong.
        msg: String,
    },
    /// Neither a folder, a manifest nor a mesh.
    #[error("{0}: not a folder, a .csv manifest or a mesh file (.obj, .off, .ply)")]
    Unknown(String),
}

/// Something skipped while listing a collection (reported; the rest goes on).
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// Path (`manifest:line` for a manifest row).
    pub path: String,
    /// Why.
    pub reason: String,
    /// A mesh the user asked for may be lost (an unreadable manifest row, a dangling link, a
    /// folder or entry that cannot be read), as opposed to an entry passed over on purpose (a
    /// symbolic-link loop, whose files were listed once already): the run counts it as failed.
    pub lost: bool,
}

/// Lists a collection.
pub fn list(input: &Path) -> Result<(Vec<Input>, Vec<Skipped>), InputError> {
    let meta = std::fs::metadata(input).map_err(|source| InputError::Io {
        path: input.display().to_string(),
        source,
    })?;
    if meta.is_dir() {
        let mut skipped = Vec::new();
        let mut files = Vec::new();
        let mut seen = HashSet::new();
        walk(input, input, &mut files, &mut skipped, &mut seen);
        files.sort_by(|a: &(String, PathBuf), b| a.0.cmp(&b.0));
        let classes = match input.join("classes.csv") {
            p if p.is_file() => read_manifest(&p)?
                .0
                .into_iter()
                .filter_map(|i| Some((i.name, i.class?)))
                .collect(),
            _ => HashMap::new(),
        };
        let inputs = files
            .into_iter()
            .map(|(name, file)| Input {
                class: classes.get(&name).cloned(),
                name,
                file,
            })
            .collect();
        Ok((inputs, skipped))
    } else if input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
    {
        read_manifest(input)
    } else if Format::from_path(input).is_some() {
        Ok((
            vec![Input {
                file: input.to_path_buf(),
                name: input.display().to_string(),
                class: None,
            }],
            Vec::new(),
        ))
    } else {
        Err(InputError::Unknown(input.display().to_string()))
    }
}

fn walk(
    root: &Path,
    dir: &Path,
    out: &mut Vec<(String, PathBuf)>,
    skipped: &mut Vec<Skipped>,
    seen: &mut HashSet<PathBuf>,
) {
    // Symlinked folders are followed once: a loop is reported and not entered again.
    let canon = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    if !seen.insert(canon) {
        skipped.push(Skipped {
            path: dir.display().to_string(),
            reason: "folder already visited (symbolic link loop)".into(),
            lost: false,
        });
        return;
    }
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => {
            skipped.push(Skipped {
                path: dir.display().to_string(),
                reason: format!("cannot read folder: {e}"),
                lost: true,
            });
            return;
        }
    };
    for entry in entries {
        let path = match entry {
            Ok(e) => e.path(),
            Err(e) => {
                skipped.push(Skipped {
                    path: dir.display().to_string(),
                    reason: format!("cannot read a folder entry: {e}"),
                    lost: true,
                });
                continue;
            }
        };
        match std::fs::metadata(&path) {
            Ok(m) if m.is_dir() => walk(root, &path, out, skipped, seen),
            Ok(m) if m.is_file() && Format::from_path(&path).is_some() => {
                let rel = path.strip_prefix(root).unwrap_or(&path);
                let name = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("/");
                out.push((name, path));
            }
            Ok(_) => {}
            Err(e) => skipped.push(Skipped {
                path: path.display().to_string(),
                reason: match std::fs::symlink_metadata(&path) {
                    Ok(m) if m.file_type().is_symlink() => {
                        format!("dangling symbolic link: {e}")
                    }
                    _ => format!("cannot read: {e}"),
                },
                lost: true,
            }),
        }
    }
}

/// Reads a manifest CSV with a `path` column and an optional `class` column. Rows are read as
/// bytes, so a path that is not UTF-8 still names its file (on Unix); its name in outputs is
/// the lossy UTF-8 rendering. A row without a path is skipped and reported, not fatal.
pub fn read_manifest(path: &Path) -> Result<(Vec<Input>, Vec<Skipped>), InputError> {
    let bytes = std::fs::read(path).map_err(|source| InputError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_manifest(&bytes, path)
}

/// [`read_manifest`] on the manifest's bytes; `path` names it and its folder is the base of
/// relative paths.
pub fn parse_manifest(bytes: &[u8], path: &Path) -> Result<(Vec<Input>, Vec<Skipped>), InputError> {
    let bad = |msg: String| InputError::Manifest {
        path: path.display().to_string(),
        msg,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .flexible(true)
        .from_reader(bytes);
    let headers = rdr.byte_headers().map_err(|e| bad(e.to_string()))?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name.as_bytes()))
    };
    let path_col = col("path").ok_or_else(|| bad("no `path` column".into()))?;
    let class_col = col("class");
    let base = path.parent().unwrap_or(Path::new("."));
    let (mut out, mut skipped) = (Vec::new(), Vec::new());
    for (i, row) in rdr.byte_records().enumerate() {
        let line = i + 2;
        let row = match row {
            Ok(r) => r,
            Err(e) => {
                skipped.push(Skipped {
                    path: format!("{}:{line}", path.display()),
                    reason: format!("unreadable row: {e}"),
                    lost: true,
                });
                continue;
            }
        };
        let raw = row.get(path_col).unwrap_or(b"");
        if raw.is_empty() {
            skipped.push(Skipped {
                path: format!("{}:{line}", path.display()),
                reason: "row has no path".into(),
                lost: true,
            });
            continue;
        }
        out.push(Input {
            file: base.join(path_from_bytes(raw)),
            class: class_col
                .and_then(|c| row.get(c))
                .filter(|c| !c.is_empty())
                .map(|c| String::from_utf8_lossy(c).into_owned()),
            name: String::from_utf8_lossy(raw).into_owned(),
        });
    }
    Ok((out, skipped))
}

#[cfg(unix)]
fn path_from_bytes(b: &[u8]) -> PathBuf {
    use std::os::unix::ffi::OsStrExt;
    PathBuf::from(std::ffi::OsStr::from_bytes(b))
}

#[cfg(not(unix))]
fn path_from_bytes(b: &[u8]) -> PathBuf {
    PathBuf::from(String::from_utf8_lossy(b).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folder_manifest_and_file() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("b/c")).unwrap();
        for p in ["z.off", "b/a.obj", "b/c/m y.ply", "notes.txt"] {
            std::fs::write(d.path().join(p), "x").unwrap();
        }
        std::fs::write(d.path().join("classes.csv"), "path,class\nz.off,zed\n").unwrap();
        let (inputs, skipped) = list(d.path()).unwrap();
        let names: Vec<_> = inputs.iter().map(|i| i.name.as_str()).collect();
        assert_eq!(names, ["b/a.obj", "b/c/m y.ply", "z.off"]);
        assert_eq!(inputs[2].class.as_deref(), Some("zed"));
        assert!(skipped.is_empty());
        let m = d.path().join("list.csv");
        std::fs::write(&m, "class,path\ncat,\"b/a.obj\"\n,missing.off\n").unwrap();
        let (inputs, skipped) = list(&m).unwrap();
        assert_eq!(inputs.len(), 2);
        assert!(skipped.is_empty());
        assert_eq!(inputs[0].class.as_deref(), Some("cat"));
        assert_eq!(inputs[1].class, None);
        assert_eq!(inputs[1].file, d.path().join("missing.off"));
        std::fs::write(&m, "path,class\n,cat\nz.off\n").unwrap();
        let (inputs, skipped) = list(&m).unwrap();
        assert_eq!((inputs.len(), skipped.len()), (1, 1));
        assert!(skipped[0].reason.contains("no path"), "{skipped:?}");
        std::fs::write(&m, "file\nx.off\n").unwrap();
        assert!(matches!(list(&m), Err(InputError::Manifest { .. })));
    }

    #[cfg(unix)]
    #[test]
    fn manifest_paths_that_are_not_utf8_still_name_their_files() {
        use std::os::unix::ffi::OsStrExt;
        let d = tempfile::tempdir().unwrap();
        let raw = b"caf\xe9 mesh.off";
        let file = d.path().join(std::ffi::OsStr::from_bytes(raw));
        std::fs::write(&file, "x").unwrap();
        let m = d.path().join("list.csv");
        let mut csv = b"path,class\n".to_vec();
        csv.extend_from_slice(raw);
        csv.extend_from_slice(b",caf\xe9\n");
        std::fs::write(&m, csv).unwrap();
        let (inputs, skipped) = list(&m).unwrap();
        assert!(skipped.is_empty());
        assert_eq!(inputs[0].file, file);
        assert!(inputs[0].file.is_file());
        assert_eq!(inputs[0].name, "caf\u{fffd} mesh.off");
        assert_eq!(inputs[0].class.as_deref(), Some("caf\u{fffd}"));
        // The same file found by walking the folder.
        let (found, _) = list(d.path()).unwrap();
        assert_eq!(found[0].file, file);
    }

    #[cfg(unix)]
    #[test]
    fn symlink_loops_are_reported_not_followed_forever() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("a")).unwrap();
        std::fs::write(d.path().join("a/m.off"), "x").unwrap();
        std::os::unix::fs::symlink(d.path(), d.path().join("a/loop")).unwrap();
        let (inputs, skipped) = list(d.path()).unwrap();
        assert_eq!(inputs.len(), 1);
        assert_eq!(skipped.len(), 1);
    }
}
