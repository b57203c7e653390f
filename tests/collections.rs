//! Collections end to end: the demo (matrix symmetric with a zero diagonal, .npy equal to the
//! CSV, scores with NN >= 0.9 for the default setting, three valid figures with one series per
//! shape), `wdd matrix`, `wdd eval --json` and `wdd plot` in SVG and PNG.

mod common;

use std::path::Path;
use wdd::retrieval;

fn ok(args: &[&str]) -> String {
    common::TestCommand::new(args).ok()
}

fn is_svg(p: &Path) -> String {
    let s = std::fs::read_to_string(p).unwrap();
    assert!(
        s.trim_start().starts_with("<svg") || s.trim_start().starts_with("<?xml"),
        "{}",
        p.display()
    );
    assert!(s.trim_end().ends_with("</svg>"));
    s
}

#[test]
fn demo_end_to_end_and_the_collection_commands() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let cache = dir.path().join("cache");
    let printed = ok(&[
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
    ]);
    assert!(printed.contains("figure"));
    // Scores.
    let scores: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scores.json")).unwrap()).unwrap();
    let nn = scores["nn"].as_f64().unwrap();
    assert!(nn >= 0.9, "demo NN {nn}");
    for k in ["ft", "st", "e", "dcg", "dunn", "pr"] {
        assert!(scores.get(k).is_some(), "scores lack {k}");
    }
    // Matrix: symmetric, zero diagonal, .npy equal to the CSV.
    let d = retrieval::read_csv(&out.join("distances.csv")).unwrap();
    let n = d.n();
    assert_eq!(n, 25);
    for i in 0..n {
        assert_eq!(d.get(i, i), 0.0);
        for j in 0..n {
            assert_eq!(d.get(i, j), d.get(j, i));
        }
    }
    let npy =
        retrieval::read_npy(&mut std::fs::File::open(out.join("distances.npy")).unwrap()).unwrap();
    assert_eq!(npy, d.values);
    let paths = std::fs::read_to_string(out.join("distances.paths.txt")).unwrap();
    assert_eq!(paths.lines().collect::<Vec<_>>(), d.labels);
    // Figures: valid SVG, one polyline per shape in the curves figure, one per method in PR.
    let curves = is_svg(&out.join("curves.svg"));
    assert!(curves.matches("<polyline").count() >= 25);
    for class in ["arm", "finger", "snake", "strip", "torus"] {
        assert!(curves.contains(class), "legend lacks {class}");
    }
    is_svg(&out.join("distances.svg"));
    is_svg(&out.join("pr.svg"));

    // The same through the separate commands, PNG included.
    let jsonl = out.join("curves.jsonl");
    // The default: the records carry parts, and `wdd matrix` combines them as the demo did.
    let combined = dir.path().join("c.csv");
    ok(&[
        "matrix",
        jsonl.to_str().unwrap(),
        "--out",
        combined.to_str().unwrap(),
    ]);
    assert_eq!(retrieval::read_csv(&combined).unwrap(), d);
    let m = dir.path().join("m.csv");
    ok(&[
        "matrix",
        jsonl.to_str().unwrap(),
        "--distance",
        "all",
        "--out",
        m.to_str().unwrap(),
    ]);
    // The records' own curves (heat, the combination's first part) by each distance.
    let fr = dir.path().join("m_frechet.csv");
    let heat = retrieval::read_csv(&fr).unwrap();
    assert_eq!(heat.labels, d.labels);
    assert_ne!(heat.values, d.values);
    let classes = out.join("meshes/classes.csv");
    let e: serde_json::Value = serde_json::from_str(&ok(&[
        "eval",
        combined.to_str().unwrap(),
        "--classes",
        classes.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(e["nn"], scores["nn"]);
    // What got confused: every scorable query has its first wrong answer, ranked from 1, and
    // the confusion counts are those of the first tiers.
    let first = e["first_wrong"].as_array().unwrap();
    assert_eq!(first.len(), 25);
    assert!(first.iter().all(|f| f["rank"].as_u64().unwrap() >= 1));
    let wrong_nn = first.iter().filter(|f| f["rank"] == 1).count() as f64;
    assert!((1.0 - wrong_nn / 25.0 - e["nn"].as_f64().unwrap()).abs() < 1e-12);
    assert!(e["confused"].is_array());
    let e_path = dir.path().join("e.json");
    std::fs::write(&e_path, e.to_string()).unwrap();
    let png = dir.path().join("c.png");
    ok(&[
        "plot",
        "curves",
        jsonl.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
    ]);
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    let heat = dir.path().join("h.png");
    ok(&[
        "plot",
        "matrix",
        fr.to_str().unwrap(),
        "--classes",
        classes.to_str().unwrap(),
        "-o",
        heat.to_str().unwrap(),
    ]);
    assert_eq!(&std::fs::read(&heat).unwrap()[..4], b"\x89PNG");
    // A chosen subset of classes: only their rows, as an SVG with one cell per pair.
    let (full_svg, sub_svg) = (dir.path().join("h.svg"), dir.path().join("h2.svg"));
    let plot_matrix = |out: &Path, only: &[&str]| {
        let mut args = vec![
            "plot",
            "matrix",
            fr.to_str().unwrap(),
            "--classes",
            classes.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        for c in only {
            args.extend(["--class", c]);
        }
        common::TestCommand::new(args)
    };
    plot_matrix(&full_svg, &[]).expect(0);
    plot_matrix(&sub_svg, &["finger", "torus"]).expect(0);
    let cells = |p: &Path| is_svg(p).matches("<rect").count();
    let (full, sub) = (cells(&full_svg), cells(&sub_svg));
    let n = d.n();
    // One cell per pair; the rest of the figure (axes, legend) is the same.
    assert_eq!(full - sub, n * n - 10 * 10, "{full} {sub}");
    plot_matrix(&sub_svg, &["nonesuch"]).expect(2);
    let pr = dir.path().join("pr.svg");
    let e2 = dir.path().join("l1.json");
    let l1 = dir.path().join("m_l1.csv");
    std::fs::write(
        &e2,
        ok(&[
            "eval",
            l1.to_str().unwrap(),
            "--classes",
            classes.to_str().unwrap(),
            "--json",
        ]),
    )
    .unwrap();
    ok(&[
        "plot",
        "pr",
        e_path.to_str().unwrap(),
        e2.to_str().unwrap(),
        "--label",
        "frechet",
        "--label",
        "l1",
        "-o",
        pr.to_str().unwrap(),
    ]);
    let svg = is_svg(&pr);
    assert!(svg.contains("frechet") && svg.contains("l1"));
    assert!(svg.matches("<polyline").count() >= 2);
}

/// The selection protocol over two collections: `demo --hard` writes its collections with
/// classes; `bench-retrieval A B` gives each setting intervals that hold its score, one pick,
/// leave-one-collection-out for each, and the same file again on a second (cached) run.
#[test]
fn bench_retrieval_over_collections_is_seeded_and_picks_one_setting() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    ok(&["demo", "--hard", "--out", out.to_str().unwrap()]);
    let kinds = out.join("hard/kinds");
    let proportions = out.join("hard/proportions");
    for c in [&kinds, &proportions] {
        let classes = std::fs::read_to_string(c.join("classes.csv")).unwrap();
        let n = classes.lines().count() - 1;
        assert!(n >= 24, "{n} shapes in {}", c.display());
        for line in classes.lines().skip(1) {
            assert!(c.join(line.split(',').next().unwrap()).exists(), "{line}");
        }
    }
    let cache = dir.path().join("cache");
    let bench = dir.path().join("bench");
    let run = || {
        ok(&[
            "bench-retrieval",
            kinds.to_str().unwrap(),
            proportions.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
            "--out",
            bench.to_str().unwrap(),
        ]);
        std::fs::read_to_string(bench.join("bench-retrieval.json")).unwrap()
    };
    let first = run();
    let v: serde_json::Value = serde_json::from_str(&first).unwrap();
    let collections = v["collections"].as_array().unwrap();
    assert_eq!(collections.len(), 2);
    for c in collections {
        let rows = c["rows"].as_array().unwrap();
        assert_eq!(
            rows.len(),
            84 + 4 + 1010,
            "84 curve settings, four baselines and 1,010 combinations"
        );
        for r in rows {
            for m in ["nn", "ft", "st"] {
                let (lo, x, hi) = (
                    r[m]["lo"].as_f64().unwrap(),
                    r[m]["value"].as_f64().unwrap(),
                    r[m]["hi"].as_f64().unwrap(),
                );
                assert!(lo <= hi && (0.0..=1.0).contains(&x), "{m}: {r}");
            }
        }
    }
    assert_eq!(v["reference"], "wave zscore frechet");
    let settings: Vec<&str> = v["standings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["setting"].as_str().unwrap())
        .collect();
    assert_eq!(
        settings.len(),
        4 * 3 * 7 + 1010,
        "curves and combinations are candidates"
    );
    assert!(settings.contains(&"combined heatw+wavew+dna"));
    assert!(settings.contains(&"combined heat+dna"));
    assert!(settings.contains(&"combined heat+dna+hks"));
    assert!(settings.contains(&v["picked"].as_str().unwrap()));
    assert_eq!(v["leave_one_out"].as_array().unwrap().len(), 2);
    assert_eq!(run(), first, "seeded and cached: the same report");
    // `--sweep` adds seven parametrised filters on every axis and distance as candidates, and
    // the default combination with each in place of its filter's part and beside it; the
    // other rows stay as they were.
    let swept = dir.path().join("swept");
    ok(&[
        "bench-retrieval",
        kinds.to_str().unwrap(),
        proportions.to_str().unwrap(),
        "--sweep",
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        swept.to_str().unwrap(),
    ]);
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(swept.join("bench-retrieval.json")).unwrap())
            .unwrap();
    let name = |r: &serde_json::Value| {
        format!(
            "{} {} {}",
            r["descriptor"].as_str().unwrap(),
            r["axis"].as_str().unwrap(),
            r["distance"].as_str().unwrap()
        )
    };
    for (c, d) in collections.iter().zip(w["collections"].as_array().unwrap()) {
        let (plain, rows) = (c["rows"].as_array().unwrap(), d["rows"].as_array().unwrap());
        assert_eq!(rows.len(), plain.len() + 7 * 21 + 7 * 2);
        let by_name: std::collections::HashMap<String, &serde_json::Value> =
            rows.iter().map(|r| (name(r), r)).collect();
        for r in plain {
            assert_eq!(by_name[&name(r)], r, "{}", name(r));
        }
        for f in [
            "wave:band=0-32",
            "wave:band=33-65",
            "wave:band=66-99",
            "wave:sigma=3.5",
            "wave:sigma=14",
            "heat:times=0-4",
            "heat:times=5-9",
        ] {
            for axis in ["zscore", "unit", "mean"] {
                assert!(
                    by_name.contains_key(&format!("{f} {axis} frechet")),
                    "{f} {axis}"
                );
            }
        }
    }
    let candidates: Vec<&str> = w["standings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["setting"].as_str().unwrap())
        .collect();
    assert_eq!(candidates.len(), settings.len() + 7 * 21 + 7 * 2);
    let passes = |name: &str| {
        w["standings"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["setting"] == name)
            .unwrap()["passes"]
            .as_u64()
            .unwrap()
    };
    assert_eq!(passes("heat:times=5-9 mean wasserstein"), 1);
    assert_eq!(
        passes("combined heat+heatw+dna"),
        1,
        "heat and heatw share one pass"
    );
    assert_eq!(passes("combined heatw+wavew+dna"), 2);
    assert_eq!(passes("combined heatw+wavew+dna+wave:sigma=14"), 3);
    assert_eq!(passes("combined dna+d2"), 0);
    for c in [
        "heat:times=5-9 mean wasserstein",
        "combined heatw+wavew+dna[heatw=heat:times=5-9]",
        "combined heatw+wavew+dna[wavew=wave:band=0-32]",
        "combined heatw+wavew+dna+wave:sigma=14",
    ] {
        assert!(candidates.contains(&c), "{c}");
    }
}

/// `demo --hard` writes two collections of solids, *objects* and *uneven*: six classes of seven
/// solids each, each mesh one piece, closed unless the scan simulation punched holes in it
/// (about three in ten). Surface nets can join two sheets at an ambiguous grid cell, so a rare
/// non-manifold edge is allowed, as in real scans. *uneven* holds other objects, each with one
/// side refined: its vertex density differs across the mesh.
#[test]
fn the_objects_collections_are_one_piece_meshes_of_six_classes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    ok(&["demo", "--hard", "--out", out.to_str().unwrap()]);
    let mut first = Vec::new();
    for name in ["objects", "uneven"] {
        let meshes = one_piece_solids(&out.join("hard").join(name));
        first.push(meshes[0].vertices[0]);
        let spread: Vec<f64> = meshes.iter().map(density_spread).collect();
        if name == "objects" {
            // A surface-nets mesh of a uniform grid is evenly sampled.
            assert!(spread.iter().all(|&s| s < 1.25), "{name}: {spread:.2?}");
        } else {
            // Vertices per area on the two sides of a plane through the centroid: at least
            // one mesh in two has a side half as dense again as the other.
            let uneven = spread.iter().filter(|&&s| s > 1.5).count();
            assert!(uneven * 2 >= meshes.len(), "{name}: {spread:.2?}");
        }
    }
    assert_ne!(first[0], first[1], "uneven draws objects of its own");
}

/// The largest ratio of vertex densities (vertices per area) between the two halves of the
/// mesh cut by a plane through its centroid, over the three coordinate axes and their
/// diagonals: near 1 for an evenly sampled mesh.
fn density_spread(m: &wdd::mesh::Mesh) -> f64 {
    let n = m.n_vertices() as f64;
    let c: [f64; 3] = std::array::from_fn(|k| m.vertices.iter().map(|v| v[k]).sum::<f64>() / n);
    let dirs = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 1.0, 0.0],
        [1.0, 0.0, 1.0],
        [0.0, 1.0, 1.0],
        [1.0, 1.0, 1.0],
        [1.0, -1.0, 0.0],
        [1.0, 0.0, -1.0],
        [0.0, 1.0, -1.0],
        [1.0, -1.0, 1.0],
        [1.0, 1.0, -1.0],
        [-1.0, 1.0, 1.0],
    ];
    let side = |p: &[f64; 3], d: &[f64; 3]| (0..3).map(|k| (p[k] - c[k]) * d[k]).sum::<f64>() > 0.0;
    dirs.iter()
        .map(|d| {
            let (mut v, mut a) = ([0.0f64; 2], [0.0f64; 2]);
            for p in &m.vertices {
                v[usize::from(side(p, d))] += 1.0;
            }
            for f in 0..m.faces.len() {
                let g: [f64; 3] = std::array::from_fn(|k| {
                    m.faces[f]
                        .iter()
                        .map(|&i| m.vertices[i as usize][k])
                        .sum::<f64>()
                        / 3.0
                });
                a[usize::from(side(&g, d))] += m.triangle_area(f);
            }
            let (d0, d1) = (v[0] / a[0], v[1] / a[1]);
            d0.max(d1) / d0.min(d1)
        })
        .fold(1.0, f64::max)
}

/// The meshes of one collection of solids, checked: 42 in six classes, one piece each, few
/// boundary and non-manifold edges, some but not all closed.
fn one_piece_solids(objects: &std::path::Path) -> Vec<wdd::mesh::Mesh> {
    let (inputs, _) = wdd::inputs::list(objects).unwrap();
    assert_eq!(inputs.len(), 42);
    let classes: std::collections::BTreeSet<_> =
        inputs.iter().map(|i| i.class.clone().unwrap()).collect();
    assert_eq!(classes.len(), 6, "{classes:?}");
    let mut closed = 0;
    let mut meshes = Vec::new();
    for i in &inputs {
        let (m, report) = wdd::mesh::load(&i.file).unwrap();
        let (boundary, non_manifold) = m.edge_counts();
        let edges = m.faces.len() * 3 / 2;
        closed += usize::from(boundary == 0);
        assert!(
            boundary * 50 < edges,
            "{}: {boundary} boundary edges",
            i.name
        );
        assert!(
            non_manifold * 1000 < m.faces.len(),
            "{}: {non_manifold} non-manifold edges",
            i.name
        );
        assert_eq!(report.components, 1, "{}", i.name);
        assert!(
            m.n_vertices() > 2000,
            "{}: {} vertices",
            i.name,
            m.n_vertices()
        );
        meshes.push(m);
    }
    assert!(
        (21..42).contains(&closed),
        "{closed} of 42 closed: some, not all, have holes"
    );
    meshes
}

/// `wdd retrieve`: the combination's matrix is its parts' matrices, each over its median, with
/// the weights given; scores beside the parts; a second run computes nothing; a bad mesh is
/// one error line, left out of the matrices, and the exit code says so.
#[test]
fn retrieve_combines_its_parts_and_reports_a_bad_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    ok(&["demo", "--hard", "--out", out.to_str().unwrap()]);
    let kinds = out.join("hard/kinds");
    let cache = dir.path().join("cache");
    let res = dir.path().join("r");
    let args = [
        "retrieve",
        kinds.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        res.to_str().unwrap(),
    ];
    let printed = ok(&args);
    assert!(printed.contains("| heatw+wavew+dna |"), "{printed}");
    for part in ["| heatw |", "| wavew |", "| dna |"] {
        assert!(printed.contains(part), "{part}: {printed}");
    }
    // Only the weighted parts are written.
    assert!(!res.join("heat.csv").exists() && !res.join("d2.csv").exists());
    let read = |name: &str| retrieval::read_matrix(&res.join(name)).unwrap();
    let (c, h, w, dna) = (
        read("combined.csv"),
        read("heatw.csv"),
        read("wavew.csv"),
        read("dna.csv"),
    );
    assert_eq!(c.n(), 24);
    assert_eq!(read("combined.npy").values, c.values);
    let typical = |m| wdd::combine::typical(m).unwrap();
    let (sh, sw, ss) = (typical(&h), typical(&w), typical(&dna));
    for i in 0..c.n() {
        assert_eq!(c.get(i, i), 0.0);
        for j in 0..c.n() {
            let want = h.get(i, j) / sh + w.get(i, j) / sw + dna.get(i, j) / ss;
            assert!(
                (c.get(i, j) - want).abs() <= 1e-9 * want.max(1.0),
                "{i} {j}"
            );
            assert_eq!(c.get(i, j), c.get(j, i));
        }
    }
    let scores: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("scores.json")).unwrap()).unwrap();
    assert!(scores["heatw+wavew+dna"]["nn"].as_f64().unwrap() >= 0.9);
    // The default chain gives the same matrix: `wdd ingest` records carry the parts and
    // `wdd matrix` combines them; with `--descriptor curve` the records carry none and the
    // matrix is their curves' (the heat part here).
    let records = dir.path().join("k.jsonl");
    ok(&[
        "ingest",
        kinds.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        records.to_str().unwrap(),
    ]);
    let chain = dir.path().join("chain.csv");
    ok(&[
        "matrix",
        records.to_str().unwrap(),
        "--out",
        chain.to_str().unwrap(),
    ]);
    assert_eq!(retrieval::read_csv(&chain).unwrap(), c);
    // The records carry the curve parts the default weighs and no other: `heatw`; `wavew` is
    // the record's own curve (the default wave filter, mean axis), which the combination reads
    // in its place (the z-scored wave curve is the same pass, but its own entry). Besides
    // ShapeDNA and D2; a combination that needs the z-scored wave curve is refused, naming it.
    let first: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(&records)
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    let parts = &first["parts"];
    let carried: Vec<&String> = parts["curves"].as_object().unwrap().keys().collect();
    assert_eq!(carried, ["heatw"], "{parts}");
    assert!(parts["dna"].as_array().unwrap().len() > 10 && parts["d2"].is_array());
    let hks = parts["hks"].as_array().unwrap();
    assert_eq!(
        hks.len(),
        wdd::baselines::HksParams::default().times.len() * 32
    );
    let r = common::TestCommand::new([
        "matrix",
        records.to_str().unwrap(),
        "--descriptor",
        "heat+wave",
    ])
    .expect(2);
    assert!(r.stderr.contains("no heat part"), "{}", r.stderr);
    let plain = dir.path().join("plain.jsonl");
    ok(&[
        "ingest",
        kinds.to_str().unwrap(),
        "--descriptor",
        "curve",
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        plain.to_str().unwrap(),
    ]);
    assert!(!std::fs::read_to_string(&plain)
        .unwrap()
        .contains("\"parts\""));
    ok(&[
        "matrix",
        plain.to_str().unwrap(),
        "--out",
        chain.to_str().unwrap(),
    ]);
    let plain_matrix = retrieval::read_csv(&chain).unwrap();
    // The same curves as the default records' own (the wave curve on the mean axis).
    let own = dir.path().join("own.csv");
    ok(&[
        "matrix",
        records.to_str().unwrap(),
        "--descriptor",
        "curve",
        "--out",
        own.to_str().unwrap(),
    ]);
    assert_eq!(retrieval::read_csv(&own).unwrap(), plain_matrix);
    // A combination the records carry no part for is refused, naming it.
    let r = common::TestCommand::new([
        "matrix",
        plain.to_str().unwrap(),
        "--descriptor",
        "wavew+d2",
    ])
    .expect(2);
    assert!(r.stderr.contains("no d2 part"), "{}", r.stderr);
    let again = common::TestCommand::new(args).run();
    assert!(
        again.stderr.contains("0 artifacts computed"),
        "{}",
        again.stderr
    );
    assert!(!again.stderr.contains(" 1 artifacts computed"));
    // Another weighting, and a bad mesh in the collection.
    std::fs::write(kinds.join("broken.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n").unwrap();
    let mut classes = std::fs::read_to_string(kinds.join("classes.csv")).unwrap();
    classes.push_str("broken.off,ring\n");
    std::fs::write(kinds.join("classes.csv"), classes).unwrap();
    let r = common::TestCommand::new([
        "retrieve",
        kinds.to_str().unwrap(),
        "--combine",
        "heat+0.5dna",
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        res.to_str().unwrap(),
    ])
    .expect(1);
    assert!(r.stderr.contains("broken.off"), "{}", r.stderr);
    assert_eq!(read("combined.csv").n(), 24, "the bad mesh is left out");
    assert!(res.join("dna.csv").exists());
    common::TestCommand::new([
        "retrieve",
        kinds.to_str().unwrap(),
        "--combine",
        "heat+cats",
    ])
    .expect(2);
    // Without --combine, the configured collection descriptor (the bad mesh is still there).
    let toml = dir.path().join("p.toml");
    std::fs::write(&toml, "[collection]\ndescriptor = \"wave+0.5dna\"\n").unwrap();
    let r = common::TestCommand::new([
        "retrieve",
        kinds.to_str().unwrap(),
        "--config",
        toml.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        res.to_str().unwrap(),
    ])
    .expect(1);
    assert!(r.stdout.contains("wave+0.5dna: 24 meshes"), "{}", r.stdout);
}
