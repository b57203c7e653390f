//! Nothing wrong passes silently: every answer wdd prints is either right or refused. One test
//! per way an answer used to go wrong: curve files read back on the wrong axis, collections
//! mixing parameter settings or holding a mesh twice, degenerate meshes without a word,
//! summaries that do not add up, messages that point to the wrong place, flags a command
//! ignores.

mod common;

use common::{arg, TestCommand};
use serde_json::Value;
use std::path::{Path, PathBuf};
use wdd::mesh::{synth, write};

fn two_meshes(dir: &Path) -> (PathBuf, PathBuf) {
    let a = dir.join("torus.off");
    let b = dir.join("tube.obj");
    write::save(&synth::jitter(&synth::torus(2.0, 0.6, 30, 12), 0.01, 1), &a).unwrap();
    write::save(&synth::tube(4.0, 0.5, 30, 12, 1.0), &b).unwrap();
    (a, b)
}

fn jsonl(text: &str) -> Vec<Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// `compare a.FORMAT b.obj` prints exactly what `compare a.obj b.obj` prints, for every file
/// format `curve` writes and both axes.
#[test]
fn a_saved_curve_compares_like_its_mesh_to_the_last_bit() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_meshes(dir.path());
    for axis in ["unit", "zscore"] {
        let direct = TestCommand::new(["compare", arg(&a), arg(&b), "--axis", axis]).ok();
        for ext in ["json", "csv"] {
            let saved = dir.path().join(format!("a-{axis}.{ext}"));
            TestCommand::new(["curve", arg(&a), "--axis", axis, "--out", arg(&saved)]).ok();
            let via = TestCommand::new(["compare", arg(&saved), arg(&b), "--axis", axis]).ok();
            assert_eq!(via, direct, "{axis} via .{ext}");
            // And back to front.
            let via = TestCommand::new(["compare", arg(&b), arg(&saved), "--axis", axis]).ok();
            let direct_ba = TestCommand::new(["compare", arg(&b), arg(&a), "--axis", axis]).ok();
            assert_eq!(via, direct_ba, "{axis} via .{ext}, reversed");
        }
        // `--out -` is the JSON record on stdout.
        let stdout = TestCommand::new(["curve", arg(&a), "--axis", axis, "--out", "-"]).ok();
        let piped = dir.path().join(format!("piped-{axis}.json"));
        std::fs::write(&piped, stdout).unwrap();
        let via = TestCommand::new(["compare", arg(&piped), arg(&b), "--axis", axis]).ok();
        assert_eq!(via, direct, "{axis} via stdout");
    }
}

/// Read without `--axis`, a saved z-scored curve is refused against a mesh on the default
/// axis, naming both axes, instead of being compared on the wrong one.
#[test]
fn curve_files_carry_their_axis_and_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_meshes(dir.path());
    let csv = dir.path().join("a.csv");
    TestCommand::new(["curve", arg(&a), "--out", arg(&csv)]).ok();
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,F"));
    let meta = lines.next().unwrap();
    assert!(
        meta.starts_with("# wdd ") && meta.contains("axis=mean") && meta.contains("params_hash="),
        "{meta}"
    );
    // The default axis reads back as the default axis.
    TestCommand::new(["compare", arg(&csv), arg(&b)]).ok();
    // A z-scored file against a mean-axis mesh is refused by name.
    let z = dir.path().join("z.csv");
    TestCommand::new(["curve", arg(&a), "--axis", "zscore", "--out", arg(&z)]).ok();
    let r = TestCommand::new(["compare", arg(&z), arg(&b)]).expect(2);
    assert!(
        r.stderr.contains("zscore axis") && r.stderr.contains("mean axis"),
        "{}",
        r.stderr
    );
    // Other parameters: refused with both hashes.
    let heat = dir.path().join("heat.json");
    TestCommand::new(["curve", arg(&a), "--filter", "heat", "--out", arg(&heat)]).ok();
    let r = TestCommand::new(["compare", arg(&heat), arg(&b)]).expect(2);
    assert!(r.stderr.contains("not comparable"), "{}", r.stderr);
    // A CSV without the metadata line is refused, with how to fix it.
    let bare = dir.path().join("bare.csv");
    let body: String = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&bare, body).unwrap();
    let r = TestCommand::new(["compare", arg(&bare), arg(&b)]).expect(2);
    assert!(r.stderr.contains("axis=mean"), "{}", r.stderr);
}

/// An output extension wdd does not write is refused before any work, for every command
/// that writes a file.
#[test]
fn an_output_format_wdd_does_not_write_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = two_meshes(dir.path());
    let txt = dir.path().join("x.txt");
    for args in [
        vec!["curve", arg(&a), "--out", arg(&txt)],
        vec!["ingest", arg(&a), "--out", arg(&txt)],
        vec!["matrix", arg(&a), "--out", arg(&txt)],
        vec!["collect", "nightly", "--out", arg(&txt)],
    ] {
        let r = TestCommand::new(&args).expect(2);
        assert!(r.stderr.contains(".txt"), "{args:?}: {}", r.stderr);
        assert!(!txt.exists(), "{args:?} wrote the file");
    }
}

/// `matrix` refuses records of two parameter settings, naming each with its count, and
/// records of one mesh twice; a record repeated exactly is merged with a message.
#[test]
fn collections_are_checked_before_they_are_compared() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_meshes(dir.path());
    let meshes = dir.path().join("m");
    std::fs::create_dir(&meshes).unwrap();
    std::fs::copy(&a, meshes.join("a.off")).unwrap();
    std::fs::copy(&b, meshes.join("b.obj")).unwrap();
    let cache = dir.path().join("cache");
    let ingest = |filter: &str| {
        TestCommand::new([
            "ingest",
            arg(&meshes),
            "--cache",
            arg(&cache),
            "--filter",
            filter,
        ])
        .ok()
    };
    let (wave, heat) = (ingest("wave"), ingest("heat"));
    let matrix = |name: &str, text: &str, extra: &[&str]| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        TestCommand::new(["matrix", arg(&p)]).args(extra)
    };
    let r = matrix("mixed.jsonl", &(wave.clone() + &heat), &[]).expect(2);
    assert!(
        r.stderr.contains("2 parameter settings")
            && r.stderr.contains("filter wave")
            && r.stderr.contains("filter heat")
            && r.stderr.matches(": 2 records").count() == 2,
        "{}",
        r.stderr
    );
    // The same file twice: merged, and said so; the matrix is the 2 x 2 one.
    let twice = matrix("twice.jsonl", &(wave.clone() + &wave), &[]).expect(0);
    assert!(
        twice.stderr.contains("2 repeated records"),
        "{}",
        twice.stderr
    );
    assert_eq!(twice.stdout.lines().count(), 3, "{}", twice.stdout);
    // One mesh under two names: refused unless asked for.
    let torus = synth::jitter(&synth::torus(2.0, 0.6, 30, 12), 0.01, 1);
    write::save(&torus, &meshes.join("a_copy.obj")).unwrap();
    let copies = ingest("wave");
    let r = matrix("copies.jsonl", &copies, &[]).expect(2);
    assert!(r.stderr.contains("are the same mesh"), "{}", r.stderr);
    let kept = matrix("copies.jsonl", &copies, &["--allow-duplicates"]).expect(0);
    assert_eq!(kept.stdout.lines().count(), 4);
    // `eval` refuses a matrix with a repeated row.
    let m = dir.path().join("dup.csv");
    std::fs::write(&m, "path,a,a\na,0.0,0.0\na,0.0,0.0\n").unwrap();
    let classes = dir.path().join("classes.csv");
    std::fs::write(&classes, "path,class\na,x\n").unwrap();
    let r = TestCommand::new(["eval", arg(&m), "--classes", arg(&classes)]).expect(2);
    assert!(r.stderr.contains("a is a row twice"), "{}", r.stderr);
}

/// A single triangle (k cut, no spread) and a two-component mesh warn on stderr and in their
/// records; `--strict` fails them (exit 1), in `curve` and in `ingest`.
#[test]
fn degenerate_meshes_are_reported_and_fail_under_strict() {
    let dir = tempfile::tempdir().unwrap();
    let tri = dir.path().join("tri.obj");
    // Equilateral: its three vertices are alike, so every filter gives one distance.
    std::fs::write(
        &tri,
        "v 0 0 0\nv 1 0 0\nv 0.5 0.8660254037844386 0\nf 1 2 3\n",
    )
    .unwrap();
    let r = TestCommand::new(["curve", arg(&tri)]).expect(0);
    let rec: Value = serde_json::from_str(&r.stdout).unwrap();
    let kinds: Vec<&str> = rec["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["k_cut", "zero_spread"], "{}", r.stdout);
    assert!(r.stderr.contains("k cut from 100 to 3"), "{}", r.stderr);
    let r = TestCommand::new(["curve", arg(&tri), "--strict"]).expect(1);
    assert!(
        r.stderr.contains("strict") && r.stdout.is_empty(),
        "{}",
        r.stderr
    );

    let two = dir.path().join("two.off");
    let pair = synth::union(&[
        synth::icosphere(2),
        synth::transform(
            &synth::icosphere(2),
            synth::rotation([0.0, 0.0, 1.0], 0.0),
            1.0,
            [5.0, 0.0, 0.0],
        ),
    ]);
    write::save(&pair, &two).unwrap();
    let r =
        TestCommand::new(["ingest", arg(&two), "--cache", arg(&dir.path().join("c"))]).expect(0);
    let rec = &jsonl(&r.stdout)[0];
    assert_eq!(rec["warnings"][0]["kind"], "components", "{}", r.stdout);
    assert_eq!(rec["warnings"][0]["components"], 2);
    assert!(r.stderr.contains("2 connected components"), "{}", r.stderr);
    let r = TestCommand::new([
        "ingest",
        arg(&two),
        "--cache",
        arg(&dir.path().join("c")),
        "--strict",
    ])
    .expect(1);
    let rec = &jsonl(&r.stdout)[0];
    assert_eq!(rec["status"], "error");
    assert!(
        rec["error"].as_str().unwrap().starts_with("strict:"),
        "{rec}"
    );
}

fn summary(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The four outcomes add up to the number of inputs, in the last line and in the JSON.
fn assert_adds_up(s: &Value, stderr: &str, inputs: u64) {
    let c = &s["counts"];
    let sum: u64 = ["ok", "failed", "skipped", "not_started"]
        .iter()
        .map(|k| c[k].as_u64().unwrap())
        .sum();
    assert_eq!(c["inputs"].as_u64(), Some(inputs), "{s}");
    assert_eq!(sum, inputs, "{s}");
    let line = format!(
        "{inputs} inputs: {} ok, {} failed, {} skipped, {} not started",
        c["ok"], c["failed"], c["skipped"], c["not_started"]
    );
    assert!(stderr.contains(&line), "{line} not in {stderr}");
}

/// A manifest row without a path and a dangling link are failures, counted once; a
/// symbolic-link loop is skipped; the summary adds up.
#[test]
fn summaries_count_every_input_once() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_meshes(dir.path());
    let cache = dir.path().join("cache");
    let manifest = dir.path().join("manifest.csv");
    std::fs::write(&manifest, "path,class\ntorus.off,t\n,x\n").unwrap();
    let s = dir.path().join("s.json");
    let r = TestCommand::new([
        "ingest",
        arg(&manifest),
        "--cache",
        arg(&cache),
        "--summary",
        arg(&s),
    ])
    .expect(1);
    assert_adds_up(&summary(&s), &r.stderr, 2);
    assert_eq!(summary(&s)["counts"]["failed"], 1);

    let folder = dir.path().join("f");
    std::fs::create_dir(&folder).unwrap();
    std::fs::copy(&a, folder.join("a.off")).unwrap();
    std::fs::copy(&b, folder.join("b.obj")).unwrap();
    std::os::unix::fs::symlink(dir.path().join("gone.obj"), folder.join("dangling.obj")).unwrap();
    std::os::unix::fs::symlink(&folder, folder.join("loop")).unwrap();
    let r = TestCommand::new([
        "ingest",
        arg(&folder),
        "--cache",
        arg(&cache),
        "--summary",
        arg(&s),
    ])
    .expect(1);
    let sum = summary(&s);
    assert_adds_up(&sum, &r.stderr, 4);
    assert_eq!(sum["counts"]["ok"], 2);
    assert_eq!(sum["counts"]["failed"], 1);
    assert_eq!(sum["counts"]["skipped"], 1);
    assert!(r.stderr.contains("dangling symbolic link"), "{}", r.stderr);
}

/// Ctrl-C during a run of large meshes: exit 130, and the summary still adds up, naming the
/// meshes that never finished.
#[test]
fn an_interrupted_run_says_what_did_not_finish() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("f");
    std::fs::create_dir(&folder).unwrap();
    // One small mesh first (its record says the run is under way), then large ones.
    write::save(&synth::icosphere(2), &folder.join("a_small.off")).unwrap();
    for i in 0..4 {
        let m = synth::jitter(&synth::torus(2.0, 0.6, 250, 100), 0.002, i);
        write::save(&m, &folder.join(format!("b_large_{i}.off"))).unwrap();
    }
    let s = dir.path().join("s.json");
    let (mut child, _cwd) = TestCommand::new([
        "ingest",
        arg(&folder),
        "--cache",
        arg(&dir.path().join("cache")),
        "--summary",
        arg(&s),
        "--threads",
        "1",
    ])
    .spawn();
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut stdout, &mut first).unwrap();
    assert!(first.contains("a_small.off"), "{first}");
    common::interrupt(&child);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("in flight"), "{stderr}");
    let sum = summary(&s);
    assert_adds_up(&sum, &stderr, 5);
    assert!(sum["interrupted"].as_bool().unwrap());
    let not_started = sum["not_started"].as_array().unwrap();
    assert!(!not_started.is_empty(), "{sum}");
    assert_eq!(
        sum["counts"]["not_started"].as_u64().unwrap() as usize,
        not_started.len()
    );
}

/// Error messages name the file and the line, once; a closed pipe is not an error.
#[test]
fn messages_point_to_the_right_place() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 x\n").unwrap();
    let r = TestCommand::new(["curve", arg(&bad)]).expect(1);
    assert!(
        r.stderr.contains("bad.obj: parse error at line 5"),
        "{}",
        r.stderr
    );

    let missing = dir.path().join("nonexist");
    let r = TestCommand::new(["ingest", arg(&missing)]).expect(2);
    assert_eq!(r.stderr.matches("No such file").count(), 1, "{}", r.stderr);

    let r = TestCommand::new(["curve", arg(dir.path())]).expect(2);
    assert!(r.stderr.contains("is a folder"), "{}", r.stderr);

    let (a, _) = two_meshes(dir.path());
    let cache = dir.path().join("cache");
    let records = dir.path().join("r.jsonl");
    TestCommand::new([
        "ingest",
        arg(&a),
        "--cache",
        arg(&cache),
        "--out",
        arg(&records),
    ])
    .ok();
    #[cfg(feature = "plot")]
    {
        let r =
            TestCommand::new(["plot", "curves", arg(&records), "-o", "/nonexist/x.svg"]).expect(2);
        assert!(
            r.stderr.contains("cannot create /nonexist/x.svg") && r.stderr.lines().count() == 1,
            "{}",
            r.stderr
        );
        let svg = TestCommand::new(["plot", "curves", arg(&records), "-o", "-"]).ok();
        assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    }

    // A closed pipe: the reader went away before the first record.
    let (mut child, _cwd) = TestCommand::new(["ingest", arg(&a), "--cache", arg(&cache)]).spawn();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("error"), "{stderr}");

    let r =
        TestCommand::new(["cache", "stats", "--cache", arg(&dir.path().join("cahce"))]).expect(2);
    assert!(r.stderr.contains("no cache there"), "{}", r.stderr);
}

/// `eval` reads the `.npy` matrix `matrix` writes (with its `.paths.txt`), with the same
/// scores as the CSV.
#[test]
fn eval_reads_both_matrix_formats() {
    let dir = tempfile::tempdir().unwrap();
    let meshes = dir.path().join("m");
    std::fs::create_dir(&meshes).unwrap();
    for (i, m) in [
        synth::torus(2.0, 0.6, 24, 10),
        synth::tube(4.0, 0.5, 24, 10, 0.0),
    ]
    .iter()
    .enumerate()
    {
        for j in 0..2 {
            let p = meshes.join(format!("{}{j}.off", ["torus", "tube"][i]));
            write::save(&synth::jitter(m, 0.01, j), &p).unwrap();
        }
    }
    let classes = dir.path().join("classes.csv");
    std::fs::write(
        &classes,
        "path,class\ntorus0.off,t\ntorus1.off,t\ntube0.off,u\ntube1.off,u\n",
    )
    .unwrap();
    let records = dir.path().join("r.jsonl");
    TestCommand::new([
        "ingest",
        arg(&meshes),
        "--cache",
        arg(&dir.path().join("c")),
        "-o",
        arg(&records),
    ])
    .ok();
    let (csv, npy) = (dir.path().join("d.csv"), dir.path().join("d.npy"));
    TestCommand::new(["matrix", arg(&records), "-o", arg(&csv)]).ok();
    TestCommand::new(["matrix", arg(&records), "-o", arg(&npy)]).ok();
    let a = TestCommand::new(["eval", arg(&csv), "--classes", arg(&classes), "--json"]).ok();
    let b = TestCommand::new(["eval", arg(&npy), "--classes", arg(&classes), "--json"]).ok();
    assert_eq!(a, b);
}

/// `spectrum` offers only the flags of the stages it runs.
#[test]
fn commands_offer_only_the_flags_they_use() {
    let help = TestCommand::new(["spectrum", "--help"]).ok();
    for flag in ["--k", "--mass", "--config"] {
        assert!(help.contains(flag), "{flag} missing: {help}");
    }
    for flag in ["--bins", "--filter", "--sampled", "--axis", "--precision"] {
        assert!(!help.contains(flag), "{flag} offered: {help}");
    }
    TestCommand::new(["spectrum", "x.off", "--bins", "10"]).expect(2);
}

/// Ctrl-C in `bench-retrieval` (a long command besides `ingest`): exit 130 with what was
/// done, through the same handler.
#[test]
fn an_interrupted_bench_says_how_far_it_got() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("f");
    std::fs::create_dir(&folder).unwrap();
    let mut classes = String::from("path,class\n");
    for i in 0..4 {
        let name = format!("torus_{i}.off");
        let m = synth::jitter(&synth::torus(2.0, 0.6, 250, 100), 0.002, i);
        write::save(&m, &folder.join(&name)).unwrap();
        classes.push_str(&format!("{name},{}\n", ["a", "b"][i as usize % 2]));
    }
    std::fs::write(folder.join("classes.csv"), classes).unwrap();
    let cache = dir.path().join("cache");
    let (mut child, _cwd) = TestCommand::new([
        "bench-retrieval",
        arg(&folder),
        "--cache",
        arg(&cache),
        "--out",
        arg(&dir.path().join("bench")),
    ])
    .spawn();
    // Under way once the first mesh's operators are stored.
    let operators = cache.join("operators");
    while !operators.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("bench-retrieval ended before it stored anything: {status}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    common::interrupt(&child);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("interrupted during wave zscore (0 of 12 settings done"),
        "{stderr}"
    );
}
