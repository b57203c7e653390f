//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod runs;

use std::ffi::OsStr;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use wdd::config::Config;
use wdd::curve::Curve;
use wdd::mesh::{self, Mesh};
use wdd::pipeline::{self, Computed, Timings};

/// Runs the default pipeline (or `cfg`) on an in-memory mesh, cleaned as a file would be.
pub fn compute(mesh: &Mesh, cfg: &Config) -> Computed {
    let raw = mesh::RawMesh {
        vertices: mesh.vertices.clone(),
        faces: mesh.faces.iter().map(|f| f.map(|i| i as u64)).collect(),
        polygons: mesh.faces.len(),
        file_vertices: mesh.vertices.len(),
        points: false,
    };
    let (m, _) = mesh::clean(raw).expect("valid mesh");
    pipeline::compute(&m, cfg, Timings::default()).expect("pipeline")
}

pub fn curve(mesh: &Mesh, cfg: &Config) -> Curve {
    compute(mesh, cfg).curve
}

/// Largest difference between two curves, over x and F.
pub fn max_diff(a: &Curve, b: &Curve) -> (f64, f64) {
    assert_eq!(a.x.len(), b.x.len());
    let dx =
        a.x.iter()
            .zip(&b.x)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    let df =
        a.f.iter()
            .zip(&b.f)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    (dx, df)
}

/// The shared real meshes, when present beside the project.
pub fn shared_meshes() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/meshes");
    p.join("classes.csv").exists().then_some(p)
}

/// The `wdd` binary as a test drives it (after ripgrep's `TestCommand`): build the command,
/// run it, assert its exit code, read its output as text.
pub struct TestCommand {
    cmd: Command,
    line: String,
    /// The working folder, fresh for each command (the default cache lands there).
    cwd: std::sync::Arc<tempfile::TempDir>,
}

/// What a finished command printed, and its exit code (`None`: killed by a signal).
#[derive(Debug)]
pub struct Ran {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl TestCommand {
    /// `wdd ARGS...`.
    pub fn new<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> TestCommand {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_wdd"));
        let mut line = String::from("wdd");
        for a in args {
            line.push(' ');
            line.push_str(&a.as_ref().to_string_lossy());
            cmd.arg(a);
        }
        let cwd = std::sync::Arc::new(tempfile::tempdir().expect("a working folder"));
        cmd.stdin(Stdio::null()).current_dir(cwd.path());
        TestCommand { cmd, line, cwd }
    }

    /// Adds arguments.
    pub fn args<S: AsRef<OsStr>>(mut self, args: impl IntoIterator<Item = S>) -> TestCommand {
        for a in args {
            self.line.push(' ');
            self.line.push_str(&a.as_ref().to_string_lossy());
            self.cmd.arg(a);
        }
        self
    }

    /// Sets an environment variable.
    pub fn env(mut self, k: &str, v: impl AsRef<OsStr>) -> TestCommand {
        self.cmd.env(k, v);
        self
    }

    /// Runs it in `dir`.
    pub fn current_dir(mut self, dir: impl AsRef<std::path::Path>) -> TestCommand {
        self.cmd.current_dir(dir);
        self
    }

    /// Runs it to the end.
    pub fn run(mut self) -> Ran {
        let out = self
            .cmd
            .output()
            .unwrap_or_else(|e| panic!("{}: {e}", self.line));
        Ran {
            code: out.status.code(),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }

    /// Runs it and asserts the exit code, showing what it printed when it differs.
    pub fn expect(self, code: i32) -> Ran {
        let line = self.line.clone();
        let r = self.run();
        assert_eq!(
            r.code,
            Some(code),
            "{line}: exit {:?}, expected {code}\nstdout: {}\nstderr: {}",
            r.code,
            r.stdout,
            r.stderr
        );
        r
    }

    /// Runs it and asserts success (exit 0); the standard output.
    pub fn ok(self) -> String {
        self.expect(0).stdout
    }

    /// Runs it to the end, as `std::process::Output`.
    pub fn output(mut self) -> std::process::Output {
        self.cmd
            .output()
            .unwrap_or_else(|e| panic!("{}: {e}", self.line))
    }

    /// Starts it with stdout and stderr piped; the working folder lives as long as the
    /// returned handle.
    pub fn spawn(mut self) -> (std::process::Child, std::sync::Arc<tempfile::TempDir>) {
        let child = self
            .cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", self.line));
        (child, self.cwd)
    }
}

/// A path as a command-line argument.
pub fn arg(p: &std::path::Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// Sends SIGINT (what Ctrl-C sends) to a running command.
pub fn interrupt(child: &std::process::Child) {
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill -INT {} failed", child.id());
}
