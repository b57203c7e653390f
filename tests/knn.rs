//! Nearest curves through the binary: `wdd index`, `wdd query` and `wdd knn` give exactly what
//! brute force over `wdd matrix` gives (ties by collection order), for a mesh query (computed
//! through the cache with the index's parameters), a curve-file query, records and an index;
//! the k-NN graph as CSV and as a SciPy CSR `.npz`; parameters that differ and damaged
//! indexes are errors that say so.

mod common;

use common::runs::{collection, ingest};
use common::TestCommand;
use serde_json::Value;
use std::path::Path;

fn arg(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The distance matrix of the records (wdd matrix's CSV), with its labels.
fn matrix(records: &Path, distance: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let out = TestCommand::new(["matrix", arg(records), "--distance", distance])
        .args(["--allow-duplicates"])
        .ok();
    let mut lines = out.lines();
    let labels: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .skip(1)
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    (labels, rows)
}

/// Brute force: row `q` sorted by distance then index, `q` itself left out if `exclude`.
fn brute(row: &[f64], q: usize, exclude: bool, k: usize) -> Vec<(usize, f64)> {
    let mut v: Vec<(usize, f64)> = row
        .iter()
        .copied()
        .enumerate()
        .filter(|(i, _)| !(exclude && *i == q))
        .collect();
    v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    v.truncate(k);
    v
}

/// The test collection ingested into `dir/cache` and indexed.
struct Indexed {
    input: std::path::PathBuf,
    cache: std::path::PathBuf,
    records: std::path::PathBuf,
    index: std::path::PathBuf,
}

fn indexed(dir: &Path) -> Indexed {
    let input = collection(dir);
    let cache = dir.join("cache");
    let records = dir.join("curves.jsonl");
    assert!(ingest(&input, &cache, &records, &[]).ok);
    let index = dir.join("curves.wddx");
    TestCommand::new(["index", arg(&records), "-o", arg(&index)]).expect(0);
    Indexed {
        input,
        cache,
        records,
        index,
    }
}

#[test]
fn query_and_knn_equal_brute_force_over_the_matrix() {
    let dir = tempfile::tempdir().unwrap();
    let Indexed {
        input,
        cache,
        records,
        index,
    } = indexed(dir.path());
    for distance in ["frechet", "l1", "cosine"] {
        let (labels, d) = matrix(&records, distance);
        let n = labels.len();
        for (q, name) in labels.iter().enumerate() {
            // A mesh of the collection, through the cache: itself first at distance 0 (and
            // its copy, if it has one, next at 0, in collection order).
            for source in [&index, &records] {
                let out = TestCommand::new(["query", arg(&input.join(name)), "--index"])
                    .args([arg(source), "--top", "4", "--json", "--distance", distance])
                    .args(["--cache", arg(&cache)])
                    .ok();
                let v: Value = serde_json::from_str(&out).unwrap();
                let got: Vec<(String, f64)> = v["results"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| {
                        (
                            r["path"].as_str().unwrap().into(),
                            r["distance"].as_f64().unwrap(),
                        )
                    })
                    .collect();
                let want: Vec<(String, f64)> = brute(&d[q], q, false, 4)
                    .into_iter()
                    .map(|(i, x)| (labels[i].clone(), x))
                    .collect();
                assert_eq!(got, want, "{distance} {name} in {}", source.display());
            }
        }
        // The k-NN graph, itself left out.
        let knn = dir.path().join(format!("knn-{distance}.csv"));
        TestCommand::new([
            "knn",
            arg(&index),
            "-k",
            "3",
            "-o",
            arg(&knn),
            "--distance",
            distance,
        ])
        .expect(0);
        let text = std::fs::read_to_string(&knn).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("path,neighbour,rank,distance"));
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), 3 * n);
        for (q, chunk) in rows.chunks(3).enumerate() {
            for (r, ((i, x), row)) in brute(&d[q], q, true, 3).into_iter().zip(chunk).enumerate() {
                assert_eq!(row[0], labels[q]);
                assert_eq!(row[1], labels[i], "{distance} row {q} rank {}", r + 1);
                assert_eq!(row[2], (r + 1).to_string());
                assert_eq!(row[3].parse::<f64>().unwrap(), x);
            }
        }
    }
}

#[test]
fn curve_queries_parameter_checks_and_damage() {
    let dir = tempfile::tempdir().unwrap();
    let Indexed {
        input,
        cache,
        records,
        index,
    } = indexed(dir.path());
    // A curve file of `wdd curve` is a query too, with the same answer as its mesh.
    let mesh = input.join("torus_a.off");
    let curve = dir.path().join("torus_a.json");
    TestCommand::new([
        "curve",
        arg(&mesh),
        "--cache",
        arg(&cache),
        "-o",
        arg(&curve),
    ])
    .expect(0);
    let by_mesh = TestCommand::new(["query", arg(&mesh), "--index", arg(&index), "--json"])
        .args(["--cache", arg(&cache)])
        .ok();
    let by_curve = TestCommand::new(["query", arg(&curve), "--index", arg(&index), "--json"]).ok();
    let results = |s: &str| serde_json::from_str::<Value>(s).unwrap()["results"].clone();
    assert_eq!(results(&by_mesh), results(&by_curve));
    // A curve of other parameters is refused, naming both hashes.
    let paper = dir.path().join("paper.json");
    TestCommand::new(["curve", arg(&mesh), "--preset", "paper", "-o", arg(&paper)])
        .args(["--cache", arg(&cache)])
        .expect(0);
    let r = TestCommand::new(["query", arg(&paper), "--index", arg(&index)]).expect(2);
    assert!(r.stderr.contains("not comparable"), "{}", r.stderr);
    // Parameters given for a mesh query must be the index's: the difference is named.
    let r = TestCommand::new([
        "query",
        arg(&mesh),
        "--index",
        arg(&index),
        "--preset",
        "paper",
    ])
    .args(["--cache", arg(&cache)])
    .expect(2);
    assert!(
        r.stderr.contains("differ from the index's: "),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains("curve.axis") || r.stderr.contains("embedding.filter"),
        "{}",
        r.stderr
    );
    // An index built without its records' parameters answers curves, not meshes.
    let blind = dir.path().join("blind.wddx");
    TestCommand::new([
        "index",
        arg(&records),
        "-o",
        arg(&blind),
        "--preset",
        "paper",
    ])
    .expect(0);
    TestCommand::new(["query", arg(&curve), "--index", arg(&blind)]).expect(0);
    let r = TestCommand::new(["query", arg(&mesh), "--index", arg(&blind)]).expect(2);
    assert!(r.stderr.contains("not known here"), "{}", r.stderr);
    // A damaged index: refused, and named.
    let mut bytes = std::fs::read(&index).unwrap();
    let last = bytes.len() - 3;
    bytes[last] ^= 0x40;
    std::fs::write(&index, &bytes).unwrap();
    let r = TestCommand::new(["knn", arg(&index), "-k", "2", "-o"])
        .args([arg(&dir.path().join("k.csv"))])
        .run();
    assert_ne!(r.code, Some(0));
    assert!(r.stderr.contains("checksum mismatch"), "{}", r.stderr);
    bytes.truncate(100);
    std::fs::write(&index, &bytes).unwrap();
    let r = TestCommand::new(["query", arg(&curve), "--index", arg(&index)]).expect(2);
    assert!(r.stderr.contains("curves.wddx"), "{}", r.stderr);
}

/// A text file's contents.
fn text(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// `wdd knn CURVES -k K -o OUT [more]`.
fn knn(curves: &Path, k: &str, out: &Path, more: &[&str]) -> common::Ran {
    TestCommand::new(["knn", arg(curves), "-k", k, "-o", arg(out)])
        .args(more.iter().copied())
        .run()
}

#[test]
fn updated_and_sharded_graphs_are_the_graph_from_scratch() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let Indexed { records, .. } = indexed(d);
    // A few hundred curves made from the six: the first 300 of 330 are the same curves.
    let (s300, s330) = (d.join("s300.jsonl"), d.join("s330.jsonl"));
    for (n, out) in [("300", &s300), ("330", &s330)] {
        TestCommand::new(["synth-curves", arg(&records), "-n", n, "-o", arg(out)]).expect(0);
    }
    assert!(text(&s330).starts_with(&text(&s300)));
    for distance in ["frechet", "l1"] {
        let scratch = |curves: &Path, name: &str| {
            let out = d.join(format!("{name}-{distance}.csv"));
            assert_eq!(
                knn(curves, "5", &out, &["--distance", distance]).code,
                Some(0)
            );
            out
        };
        let (g300, g330) = (scratch(&s300, "g300"), scratch(&s330, "g330"));
        // Added curves: from the CSV and from the .npz, equal to the graph from scratch.
        let npz = d.join(format!("g300-{distance}.npz"));
        assert_eq!(
            knn(&s300, "5", &npz, &["--distance", distance]).code,
            Some(0)
        );
        for previous in [&g300, &npz] {
            let out = d.join("updated.csv");
            let r = knn(
                &s330,
                "5",
                &out,
                &["--distance", distance, "--update", arg(previous)],
            );
            assert_eq!(r.code, Some(0), "{}", r.stderr);
            assert!(r.stderr.contains("30 curves added"), "{}", r.stderr);
            assert_eq!(
                text(&out),
                text(&g330),
                "{distance} from {}",
                previous.display()
            );
        }
        // Removed curves (and one added back in the middle): rows that listed them are
        // searched again.
        let all = text(&s330);
        let kept: String = all
            .lines()
            .enumerate()
            .filter(|(i, _)| ![4, 17, 200].contains(i))
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        let fewer = d.join("fewer.jsonl");
        std::fs::write(&fewer, kept).unwrap();
        let g_fewer = scratch(&fewer, "gfewer");
        let out = d.join("updated.csv");
        let r = knn(
            &fewer,
            "5",
            &out,
            &["--distance", distance, "--update", arg(&g330)],
        );
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        assert!(r.stderr.contains("3 removed"), "{}", r.stderr);
        assert_eq!(text(&out), text(&g_fewer), "{distance} after removals");
        let r = knn(
            &s330,
            "5",
            &out,
            &["--distance", distance, "--update", arg(&g_fewer)],
        );
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        assert_eq!(text(&out), text(&g330), "{distance} after adding back");
        // Shards through the store, collected.
        let cache = d.join(format!("runs-{distance}"));
        for i in 0..3 {
            let shard = format!("{i}/3");
            TestCommand::new(["knn", arg(&s330), "-k", "5", "--distance", distance])
                .args(["--run", "night", "--shard", &shard, "--cache", arg(&cache)])
                .expect(0);
        }
        // Without --distance, the one the run holds rows of.
        let collected = d.join("collected.csv");
        TestCommand::new(["collect", "night", "--knn", arg(&collected), "-k", "5"])
            .args(["--cache", arg(&cache)])
            .expect(0);
        assert_eq!(text(&collected), text(&g330), "{distance} from shards");
    }
    // A run with rows of two distances: collect asks which, and takes the one it is told.
    let cache = d.join("runs-two");
    for distance in ["frechet", "l1"] {
        TestCommand::new(["knn", arg(&s330), "-k", "5", "--distance", distance])
            .args(["--run", "two", "--shard", "0/1", "--cache", arg(&cache)])
            .expect(0);
    }
    let two = d.join("two.csv");
    let r = TestCommand::new(["collect", "two", "--knn", arg(&two), "-k", "5"])
        .args(["--cache", arg(&cache)])
        .run();
    assert!(
        r.code != Some(0) && r.stderr.contains("several distances (frechet, l1)"),
        "{}",
        r.stderr
    );
    TestCommand::new(["collect", "two", "--knn", arg(&two), "-k", "5"])
        .args(["--distance", "l1", "--cache", arg(&cache)])
        .expect(0);
    assert_eq!(text(&two), text(&d.join("g330-l1.csv")));
    // What an update refuses, and says why.
    let g300 = d.join("g300-frechet.csv");
    let out = d.join("refused.csv");
    let r = knn(&s330, "6", &out, &["--update", arg(&g300)]);
    assert_eq!(r.code, Some(2));
    assert!(r.stderr.contains("not min(--k 6"), "{}", r.stderr);
    let r = knn(
        &s330,
        "5",
        &out,
        &["--update", arg(&g300), "--distance", "linf"],
    );
    assert_eq!(r.code, Some(2));
    assert!(r.stderr.contains("another distance"), "{}", r.stderr);
    let mut reordered: Vec<String> = text(&s330).lines().map(String::from).collect();
    reordered.swap(1, 2);
    let shuffled = d.join("shuffled.jsonl");
    std::fs::write(&shuffled, reordered.join("\n") + "\n").unwrap();
    let r = knn(
        &shuffled,
        "5",
        &out,
        &["--update", arg(&g300), "--distance", "frechet"],
    );
    assert_eq!(r.code, Some(2));
    assert!(r.stderr.contains("another order"), "{}", r.stderr);
    assert!(!out.exists(), "nothing written when refused");
    // A missing shard: the graph is not written, and collect fails.
    let cache = d.join("runs-missing");
    TestCommand::new(["knn", arg(&s300), "-k", "5", "--run", "part"])
        .args(["--shard", "0/2", "--cache", arg(&cache)])
        .expect(0);
    let r = TestCommand::new(["collect", "part", "--knn", arg(&out), "-k", "5"])
        .args(["--cache", arg(&cache)])
        .run();
    assert_ne!(r.code, Some(0));
    assert!(r.stderr.contains("k-NN shards missing: 1"), "{}", r.stderr);
    assert!(!out.exists());
}

#[test]
fn synthetic_curves_as_an_index_are_the_records_indexed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let Indexed { records, .. } = indexed(d);
    let (jsonl, wddx) = (d.join("s.jsonl"), d.join("s.wddx"));
    for out in [&jsonl, &wddx] {
        TestCommand::new(["synth-curves", arg(&records), "-n", "500", "-o", arg(out)])
            .args(["--seed", "9"])
            .expect(0);
    }
    let (a, b) = (d.join("a.csv"), d.join("b.csv"));
    assert_eq!(knn(&jsonl, "4", &a, &[]).code, Some(0));
    assert_eq!(knn(&wddx, "4", &b, &[]).code, Some(0));
    assert_eq!(text(&a), text(&b));
    let lines = text(&jsonl);
    assert_eq!(lines.lines().count(), 500);
    let first: Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert!(first["path"].as_str().unwrap().starts_with("synthetic/"));
    assert_eq!(first["status"], "ok");
}
