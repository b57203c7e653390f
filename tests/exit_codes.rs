//! The exit codes the README promises a nightly job: 0 all good, 1 finished with failed items,
//! 2 usage or fatal error (nothing useful ran), 130 interrupted (asserted in
//! `tests/refusals.rs`, which sends the signal).

mod common;

use common::{arg, TestCommand};
use wdd::mesh::{synth, write};

#[test]
fn zero_when_everything_was_done() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("torus.off");
    write::save(&synth::torus(2.0, 0.6, 24, 10), &m).unwrap();
    TestCommand::new(["curve", arg(&m)]).expect(0);
    TestCommand::new(["spectrum", arg(&m), "--k", "10"]).expect(0);
    TestCommand::new(["ingest", arg(&m), "--cache", arg(&dir.path().join("c"))]).expect(0);
    TestCommand::new(["cache", "verify", "--cache", arg(&dir.path().join("c"))]).expect(0);
}

#[test]
fn one_when_items_failed() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("f");
    std::fs::create_dir(&folder).unwrap();
    write::save(&synth::torus(2.0, 0.6, 24, 10), &folder.join("good.off")).unwrap();
    std::fs::write(folder.join("bad.off"), "OFF\n3 1 0\n0 0 0\n").unwrap();
    let cache = dir.path().join("c");
    // A bad mesh in a batch: the rest is done, the exit says something failed.
    let r = TestCommand::new(["ingest", arg(&folder), "--cache", arg(&cache)]).expect(1);
    assert_eq!(r.stdout.lines().count(), 2, "both records are written");
    // The mesh of a single-mesh command.
    TestCommand::new(["curve", arg(&folder.join("bad.off"))]).expect(1);
    TestCommand::new(["spectrum", arg(&folder.join("bad.off"))]).expect(1);
    TestCommand::new([
        "compare",
        arg(&folder.join("bad.off")),
        arg(&folder.join("good.off")),
    ])
    .expect(1);
    // A corrupt cache entry: found, removed, reported.
    let entry = walk(&cache)
        .into_iter()
        .find(|p| p.to_string_lossy().contains("curve"))
        .expect("a curve entry");
    let mut bytes = std::fs::read(&entry).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&entry, bytes).unwrap();
    TestCommand::new(["cache", "verify", "--cache", arg(&cache)]).expect(1);
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn two_when_nothing_useful_ran() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("torus.off");
    write::save(&synth::torus(2.0, 0.6, 24, 10), &m).unwrap();
    let missing = dir.path().join("missing.off");
    // A bad flag or value (clap's usage errors).
    TestCommand::new(["curve", arg(&m), "--no-such-flag"]).expect(2);
    TestCommand::new(["curve", arg(&m), "--filter", "nope"]).expect(2);
    // Invalid parameters.
    TestCommand::new(["curve", arg(&m), "--k", "0"]).expect(2);
    // A missing input.
    TestCommand::new(["curve", arg(&missing)]).expect(2);
    TestCommand::new(["ingest", arg(&missing)]).expect(2);
    TestCommand::new(["compare", arg(&missing), arg(&m)]).expect(2);
    // An output wdd does not write.
    TestCommand::new(["curve", arg(&m), "--out", "x.bmp"]).expect(2);
    // An unusable cache: a file where the folder should be, or a misspelt folder.
    let file = dir.path().join("not-a-folder");
    std::fs::write(&file, "x").unwrap();
    TestCommand::new(["ingest", arg(&m), "--cache", arg(&file)]).expect(2);
    TestCommand::new(["cache", "stats", "--cache", arg(&dir.path().join("nope"))]).expect(2);
    // A run that does not exist.
    TestCommand::new(["collect", "nightly", "--cache", arg(&dir.path().join("c"))]).expect(2);
}
