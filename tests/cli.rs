//! The `wdd` binary's output contracts: `spectrum --json`, `curve --out FILE.json|.csv`,
//! `compare` (a bare number on the last line), and one error line with a non-zero exit.

use std::path::{Path, PathBuf};
use std::process::Output;
use wdd::mesh::{synth, write};

mod common;

fn wdd(args: &[&str]) -> Output {
    common::TestCommand::new(args).output()
}

fn ok(args: &[&str]) -> String {
    common::TestCommand::new(args).ok()
}

fn meshes(dir: &Path) -> (PathBuf, PathBuf) {
    let a = dir.join("torus.off");
    let b = dir.join("tube.ply");
    write::save(&synth::jitter(&synth::torus(2.0, 0.6, 40, 16), 0.01, 1), &a).unwrap();
    write::save(&synth::tube(4.0, 0.5, 40, 16, 1.0), &b).unwrap();
    (a, b)
}

#[test]
fn spectrum_json_contract() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = meshes(dir.path());
    let v: serde_json::Value = serde_json::from_str(&ok(&[
        "spectrum",
        a.to_str().unwrap(),
        "--k",
        "30",
        "--json",
    ]))
    .unwrap();
    let ev: Vec<f64> = serde_json::from_value(v["eigenvalues"].clone()).unwrap();
    assert_eq!(ev.len(), 30);
    assert!(ev.windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(v["n_vertices"], 640);
    assert!(v["max_residual"].as_f64().unwrap() < 1e-8);
    // Plain output: one eigenvalue per line.
    assert_eq!(
        ok(&["spectrum", a.to_str().unwrap(), "--k", "30"])
            .lines()
            .count(),
        30
    );
}

#[test]
fn curve_json_and_csv_contracts() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = meshes(dir.path());
    let json = dir.path().join("c.json");
    ok(&[
        "curve",
        a.to_str().unwrap(),
        "--filter",
        "heat",
        "--out",
        json.to_str().unwrap(),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in [
        "x",
        "F",
        "eigenvalues",
        "n_vertices",
        "filter",
        "mode",
        "params",
        "timings",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["x"].as_array().unwrap().len(), 100);
    assert_eq!(v["F"].as_array().unwrap().len(), 100);
    assert_eq!(v["filter"], "heat");
    assert_eq!(v["mode"], "exact");
    let csv = dir.path().join("c.csv");
    ok(&[
        "curve",
        a.to_str().unwrap(),
        "--bins",
        "49",
        "--out",
        csv.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "x,F");
    assert!(lines[1].starts_with("# wdd ") && lines[1].contains("axis=mean"));
    assert_eq!(lines.len(), 52);
    assert!(lines[51].ends_with(",1.0"));
    // Sampled mode is recorded as such.
    let v: serde_json::Value = serde_json::from_str(&ok(&[
        "curve",
        a.to_str().unwrap(),
        "--sampled",
        "--eps",
        "0.01",
    ]))
    .unwrap();
    assert_eq!(v["mode"], "sampled");
    assert_eq!(v["sample"]["eps"], 0.01);
}

#[test]
fn compare_prints_a_bare_number() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = meshes(dir.path());
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let last = |s: String| s.lines().last().unwrap().trim().parse::<f64>().unwrap();
    let d = last(ok(&["compare", a, b]));
    assert!(d > 0.0 && d.is_finite());
    assert_eq!(last(ok(&["compare", a, a])), 0.0);
    for dist in ["hausdorff", "l1", "linf", "correlation", "cosine"] {
        assert!(last(ok(&["compare", a, b, "--distance", dist])) >= 0.0);
    }
    // A curve file compares like its mesh.
    let json = dir.path().join("a.json");
    ok(&["curve", a, "--out", json.to_str().unwrap()]);
    assert_eq!(last(ok(&["compare", json.to_str().unwrap(), a])), 0.0);
    assert_eq!(last(ok(&["compare", json.to_str().unwrap(), b])), d);
}

/// A curve file is compared by the distance its parameters name, not the configuration's:
/// two `--preset paper` files (JSON and CSV) by Fréchet without being told, as their meshes
/// are under the preset; `--distance` still overrides; the CSV says its distance.
#[test]
fn curve_files_are_compared_by_their_own_distance() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = meshes(dir.path());
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let last = |s: String| s.lines().last().unwrap().trim().parse::<f64>().unwrap();
    let (ja, cb) = (dir.path().join("a.json"), dir.path().join("b.csv"));
    let (ja, cb) = (ja.to_str().unwrap(), cb.to_str().unwrap());
    ok(&["curve", a, "--preset", "paper", "--out", ja]);
    ok(&["curve", b, "--preset", "paper", "--out", cb]);
    assert!(std::fs::read_to_string(cb)
        .unwrap()
        .lines()
        .nth(1)
        .unwrap()
        .ends_with(" distance=frechet"));
    let frechet = last(ok(&["compare", a, b, "--preset", "paper"]));
    assert_eq!(
        frechet,
        last(ok(&[
            "compare",
            a,
            b,
            "--preset",
            "paper",
            "--distance",
            "frechet"
        ]))
    );
    assert_eq!(last(ok(&["compare", ja, cb])), frechet);
    assert_eq!(last(ok(&["compare", cb, ja])), frechet);
    let w1 = last(ok(&["compare", ja, cb, "--distance", "wasserstein"]));
    assert!(w1 > 0.0 && w1 != frechet, "{w1} {frechet}");
    // `curve --distance` names another.
    let l1 = dir.path().join("l1.csv");
    ok(&[
        "curve",
        b,
        "--distance",
        "l1",
        "--out",
        l1.to_str().unwrap(),
    ]);
    let meta = std::fs::read_to_string(&l1).unwrap();
    assert!(
        meta.lines().nth(1).unwrap().ends_with(" distance=l1"),
        "{meta}"
    );
    // A CSV written before the field is read as Fréchet's, the default it was written under.
    let text = std::fs::read_to_string(cb).unwrap();
    std::fs::write(cb, text.replace(" distance=frechet", "")).unwrap();
    assert_eq!(last(ok(&["compare", cb, ja])), frechet);
}

#[test]
fn failures_exit_non_zero_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.off");
    std::fs::write(&bad, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n").unwrap();
    let out = wdd(&["curve", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "a bad mesh is a failed item");
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("broken.off") && err.contains("vertex 5"),
        "{err}"
    );
    let out = wdd(&["curve", bad.to_str().unwrap(), "--bins", "0"]);
    assert_eq!(out.status.code(), Some(2), "bad parameters: nothing ran");
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("histogram.bins"));
}

/// `--kernel` picks the build of the all-pairs pass: every build this processor has gives the
/// same curve, the record says which one ran, and one it lacks (or an unknown name) is refused
/// before anything runs, with the missing feature named.
#[test]
fn kernel_flag_runs_the_named_build_or_refuses_it() {
    use wdd::histogram::Kernel;
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = meshes(dir.path());
    let mut curves = Vec::new();
    for k in Kernel::ALL {
        let out = dir.path().join(format!("{}.json", k.name()));
        let args = [
            "curve",
            a.to_str().unwrap(),
            "--kernel",
            k.name(),
            "--out",
            out.to_str().unwrap(),
        ];
        if k.available() {
            ok(&args);
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
            assert_eq!(v["kernel"], k.name());
            curves.push((k, v["F"].clone(), v["x"].clone()));
        } else {
            let res = wdd(&args);
            assert_eq!(
                res.status.code(),
                Some(2),
                "{k:?} ran on a processor without it"
            );
            let err = String::from_utf8_lossy(&res.stderr);
            assert!(
                err.contains("histogram.kernel") && err.contains("lacks"),
                "{err}"
            );
            assert!(!out.exists());
        }
    }
    // The counts, so F, are the same; x on the (default) mean axis is the bin edges over the
    // curve's own mean, from the extremes, which the builds compute to the last bit or two.
    let values = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    for (k, f, x) in &curves[1..] {
        assert_eq!(f, &curves[0].1, "{k:?} against portable");
        for (a, b) in values(x).iter().zip(values(&curves[0].2)) {
            assert!(
                (a - b).abs() <= 1e-13 * b.abs(),
                "{k:?} against portable: x {a} and {b}"
            );
        }
    }
    let res = wdd(&["curve", a.to_str().unwrap(), "--kernel", "sse9"]);
    assert_eq!(res.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&res.stderr).contains("sse9"));
}

/// `--pair-weights area` weighs each pair by its lumped masses, on sampled pairs and on all
/// of them: the record names it in its parameters, its curve differs from the vertex-weighted
/// one, and with exact pairs it counts every pair once.
#[test]
fn pair_weights_flag_weighs_pairs_by_mass() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = meshes(dir.path());
    let curve = |weights: &str, sampled: bool| {
        let out = dir.path().join(format!("{weights}-{sampled}.json"));
        let mut args = vec!["curve", a.to_str().unwrap(), "--pair-weights", weights];
        if sampled {
            args.extend(["--sampled", "--eps", "0.01"]);
        }
        args.extend(["--out", out.to_str().unwrap()]);
        ok(&args);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        v
    };
    for sampled in [true, false] {
        let (area, vertex) = (curve("area", sampled), curve("vertex", sampled));
        assert_eq!(area["params"]["histogram"]["weights"], "area");
        assert!(vertex["params"]["histogram"].get("weights").is_none());
        assert_ne!(area["F"], vertex["F"]);
        assert_ne!(area["params_hash"], vertex["params_hash"]);
        assert_eq!(area["mode"], vertex["mode"]);
        if !sampled {
            let n = area["n_vertices"].as_u64().unwrap();
            assert_eq!(area["mode"], "exact");
            assert_eq!(area["stats"]["n_pairs"].as_u64(), Some(n * (n - 1) / 2));
        }
    }
}

/// Records name the distance their parameters compare curves by (`curve.distance`), and
/// `wdd matrix` of their curves takes it when not told: Wasserstein-1 by default, Fréchet
/// under `--preset paper`; a record older than the field is compared by Fréchet.
#[test]
fn records_name_their_distance_and_matrix_takes_it() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("m");
    std::fs::create_dir(&folder).unwrap();
    let (_, _) = meshes(&folder);
    let cache = dir.path().join("cache");
    let matrix = |records: &Path, extra: &[&str]| -> String {
        let out = dir.path().join("D.csv");
        let mut args = vec!["matrix", records.to_str().unwrap(), "--out"];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        ok(&args);
        std::fs::read_to_string(&out).unwrap()
    };
    for (flags, name) in [
        (&["--descriptor", "curve"][..], "wasserstein"),
        (&["--preset", "paper"][..], "frechet"),
        (&["--descriptor", "curve", "--distance", "l1"][..], "l1"),
    ] {
        let records = dir.path().join(format!("{name}.jsonl"));
        let mut args = vec!["ingest", folder.to_str().unwrap(), "--cache"];
        args.push(cache.to_str().unwrap());
        args.extend_from_slice(flags);
        args.extend(["--out", records.to_str().unwrap()]);
        ok(&args);
        let text = std::fs::read_to_string(&records).unwrap();
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            assert_eq!(v["distance"], name, "{line}");
        }
        let own = matrix(&records, &[]);
        assert_eq!(own, matrix(&records, &["--distance", name]), "{name}");
        let other = if name == "frechet" {
            "wasserstein"
        } else {
            "frechet"
        };
        assert_ne!(own, matrix(&records, &["--distance", other]), "{name}");
        // Without the field (a record of an older wdd): Fréchet.
        let old: String = text
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("distance");
                format!("{v}\n")
            })
            .collect();
        let older = dir.path().join("older.jsonl");
        std::fs::write(&older, old).unwrap();
        assert_eq!(
            matrix(&older, &[]),
            matrix(&records, &["--distance", "frechet"])
        );
    }
}
