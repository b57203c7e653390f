//! Collections of curves: distance matrices, retrieval scores (docs/spec.md §7, Princeton Shape
//! Benchmark conventions, Shilane et al. 2004) and the Dunn index, plus the matrix file formats
//! (labelled CSV, NumPy `.npy`).
//!
//! Rankings exclude the query and break distance ties by collection order. Queries whose class
//! has no other member cannot score and are left out of every average (and counted).

use crate::curve::{distances_within, Columns, Curve, DistanceKind, GroundMetric};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::path::Path;

/// A symmetric distance matrix with labels.
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceMatrix {
    /// Row and column labels (mesh paths).
    pub labels: Vec<String>,
    /// Row-major `n x n` values.
    pub values: Vec<f64>,
}

impl DistanceMatrix {
    /// Size `n`.
    pub fn n(&self) -> usize {
        self.labels.len()
    }
    /// Entry `(i, j)`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.values[i * self.n() + j]
    }
    /// The matrix of the items `keep` (indices, in that order).
    pub fn subset(&self, keep: &[usize]) -> DistanceMatrix {
        DistanceMatrix {
            labels: keep.iter().map(|&i| self.labels[i].clone()).collect(),
            values: keep
                .iter()
                .flat_map(|&i| keep.iter().map(move |&j| (i, j)))
                .map(|(i, j)| self.get(i, j))
                .collect(),
        }
    }
}

/// All-pairs distances between curves (upper triangle in parallel, mirrored; zero diagonal).
pub fn matrix(
    labels: Vec<String>,
    curves: &[Curve],
    kind: DistanceKind,
    g: GroundMetric,
) -> DistanceMatrix {
    let n = curves.len();
    let upper = upper_rows(curves, 0..n, kind, g);
    assemble(labels, &[(0..n, upper)]).expect("the whole upper triangle")
}

/// The upper-triangle entries `d(i, j)`, `j > i`, of rows `rows`, row after row (what one
/// shard of a distributed matrix computes; [`assemble`] puts blocks together).
pub fn upper_rows(
    curves: &[Curve],
    rows: std::ops::Range<usize>,
    kind: DistanceKind,
    g: GroundMetric,
) -> Vec<f64> {
    let n = curves.len();
    let per_row: Vec<Vec<f64>> = rows
        .into_par_iter()
        .map(|i| {
            let rest: Vec<Columns<'_>> = curves[i + 1..n].iter().map(Curve::columns).collect();
            distances_within(curves[i].columns(), &rest, kind, g, f64::INFINITY)
                .into_iter()
                .map(|d| d.unwrap_or(f64::INFINITY))
                .collect()
        })
        .collect();
    per_row.concat()
}

/// The symmetric matrix from blocks of [`upper_rows`]; `Err` names the first row no block
/// covers, or a block whose length does not fit its rows.
pub fn assemble(
    labels: Vec<String>,
    blocks: &[(std::ops::Range<usize>, Vec<f64>)],
) -> Result<DistanceMatrix, String> {
    let n = labels.len();
    let mut values = vec![0.0; n * n];
    let mut covered = vec![false; n];
    for (rows, upper) in blocks {
        let want: usize = rows.clone().map(|i| n.saturating_sub(i + 1)).sum();
        if rows.end > n || upper.len() != want {
            return Err(format!(
                "block of rows {}..{} has {} values, expected {want} (n = {n})",
                rows.start,
                rows.end,
                upper.len()
            ));
        }
        let mut at = 0;
        for i in rows.clone() {
            covered[i] = true;
            for j in i + 1..n {
                let d = upper[at];
                at += 1;
                values[i * n + j] = d;
                values[j * n + i] = d;
            }
        }
    }
    if let Some(i) = covered.iter().position(|c| !c) {
        return Err(format!("row {i} ({}) is in no block", labels[i]));
    }
    Ok(DistanceMatrix { labels, values })
}

/// Recall levels of the precision–recall curve: 0.05, 0.10, ..., 1.00.
pub const RECALL: [f64; 20] = [
    0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55, 0.60, 0.65, 0.70, 0.75, 0.80,
    0.85, 0.90, 0.95, 1.00,
];

/// Scores of query `q` against the ranking of every other item by `dist`.
pub fn score_query(q: usize, classes: &[String], dist: impl Fn(usize) -> f64) -> Option<Scores> {
    let n = classes.len();
    let relevant = classes
        .iter()
        .enumerate()
        .filter(|&(i, c)| i != q && *c == classes[q])
        .count();
    if relevant == 0 {
        return None;
    }
    let mut order: Vec<usize> = (0..n).filter(|&i| i != q).collect();
    order.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
    let hit: Vec<bool> = order.iter().map(|&i| classes[i] == classes[q]).collect();
    let hits_in = |k: usize| hit.iter().take(k).filter(|&&h| h).count() as f64;
    let r = relevant as f64;
    let e = {
        let h = hits_in(32);
        let (p, rec) = (h / 32f64.min(hit.len() as f64), h / r);
        if h > 0.0 {
            2.0 * p * rec / (p + rec)
        } else {
            0.0
        }
    };
    let dcg: f64 = hit
        .iter()
        .enumerate()
        .filter(|(_, &h)| h)
        .map(|(i, _)| {
            if i == 0 {
                1.0
            } else {
                1.0 / ((i + 1) as f64).log2()
            }
        })
        .sum();
    let ideal: f64 = (0..relevant)
        .map(|i| {
            if i == 0 {
                1.0
            } else {
                1.0 / ((i + 1) as f64).log2()
            }
        })
        .sum();
    // Precision at each relevant item, then interpolated: max precision at recall >= level.
    let mut points = Vec::with_capacity(relevant);
    let mut found = 0.0;
    for (i, &h) in hit.iter().enumerate() {
        if h {
            found += 1.0;
            points.push((found / r, found / (i + 1) as f64));
        }
    }
    let pr = RECALL
        .iter()
        .map(|&level| {
            points
                .iter()
                .filter(|(rec, _)| *rec >= level - 1e-12)
                .map(|(_, p)| *p)
                .fold(0.0, f64::max)
        })
        .collect();
    Some(Scores {
        queries: 1,
        nn: if hit[0] { 1.0 } else { 0.0 },
        ft: hits_in(relevant) / r,
        st: hits_in(2 * relevant) / r,
        e,
        dcg: dcg / ideal,
        pr,
    })
}

/// Retrieval scores: of one query (`queries = 1`) or averaged over several.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Scores {
    /// Queries averaged.
    pub queries: usize,
    /// Nearest neighbour.
    pub nn: f64,
    /// First tier.
    pub ft: f64,
    /// Second tier.
    pub st: f64,
    /// E-measure.
    pub e: f64,
    /// Discounted cumulative gain.
    pub dcg: f64,
    /// Mean interpolated precision at [`RECALL`].
    pub pr: Vec<f64>,
}

fn average(q: &[Scores]) -> Scores {
    let n = q.len().max(1) as f64;
    let mean = |f: fn(&Scores) -> f64| q.iter().map(f).sum::<f64>() / n;
    Scores {
        queries: q.len(),
        nn: mean(|s| s.nn),
        ft: mean(|s| s.ft),
        st: mean(|s| s.st),
        e: mean(|s| s.e),
        dcg: mean(|s| s.dcg),
        pr: (0..RECALL.len())
            .map(|k| q.iter().map(|s| s.pr[k]).sum::<f64>() / n)
            .collect(),
    }
}

/// Everything `wdd eval` reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Evaluation {
    /// Averages over all scorable queries (micro-average).
    #[serde(flatten)]
    pub all: Scores,
    /// Dunn index.
    pub dunn: f64,
    /// The recall levels of `pr`.
    pub recall: Vec<f64>,
    /// Per class.
    pub classes: BTreeMap<String, Scores>,
    /// Queries left out because their class has one member.
    pub skipped_singletons: usize,
    /// Class pairs by how often one's shapes appear in the other's first tier, most first
    /// (pairs never confused are left out).
    pub confused: Vec<Confusion>,
    /// Each scorable query's first answer of another class, earliest first (a rank of 1 is a
    /// wrong nearest neighbour).
    pub first_wrong: Vec<FirstWrong>,
}

/// Two classes and how many first-tier answers mixed them up (either way).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Confusion {
    /// One class (the smaller name).
    pub a: String,
    /// The other.
    pub b: String,
    /// Answers of one class in the first tier of a query of the other.
    pub count: usize,
}

/// A query's first answer of another class.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FirstWrong {
    /// The query's label.
    pub query: String,
    /// Its class.
    pub class: String,
    /// The answer's rank (1 = nearest).
    pub rank: usize,
    /// The answer's label.
    pub answer: String,
    /// The answer's class.
    pub answer_class: String,
    /// Their distance.
    pub distance: f64,
}

/// What got confused: class pairs mixed in first tiers, and each query's first wrong answer.
pub fn confusions(d: &DistanceMatrix, classes: &[String]) -> (Vec<Confusion>, Vec<FirstWrong>) {
    let n = d.n();
    let mut pairs: BTreeMap<(String, String), usize> = BTreeMap::new();
    let mut first = Vec::new();
    for q in 0..n {
        let members = classes.iter().filter(|c| **c == classes[q]).count();
        if members < 2 {
            continue;
        }
        let mut order: Vec<usize> = (0..n).filter(|&i| i != q).collect();
        order.sort_by(|&a, &b| d.get(q, a).total_cmp(&d.get(q, b)).then(a.cmp(&b)));
        for &i in &order[..members - 1] {
            if classes[i] != classes[q] {
                let (a, b) = if classes[q] < classes[i] {
                    (&classes[q], &classes[i])
                } else {
                    (&classes[i], &classes[q])
                };
                *pairs.entry((a.clone(), b.clone())).or_default() += 1;
            }
        }
        if let Some((rank, &i)) = order
            .iter()
            .enumerate()
            .find(|(_, &i)| classes[i] != classes[q])
        {
            first.push(FirstWrong {
                query: d.labels[q].clone(),
                class: classes[q].clone(),
                rank: rank + 1,
                answer: d.labels[i].clone(),
                answer_class: classes[i].clone(),
                distance: d.get(q, i),
            });
        }
    }
    let mut confused: Vec<Confusion> = pairs
        .into_iter()
        .map(|((a, b), count)| Confusion { a, b, count })
        .collect();
    confused.sort_by(|x, y| {
        y.count
            .cmp(&x.count)
            .then_with(|| (&x.a, &x.b).cmp(&(&y.a, &y.b)))
    });
    first.sort_by(|x, y| x.rank.cmp(&y.rank).then_with(|| x.query.cmp(&y.query)));
    (confused, first)
}

/// Scores a distance matrix against class labels (one per row).
pub fn evaluate(d: &DistanceMatrix, classes: &[String]) -> Evaluation {
    let n = d.n();
    assert_eq!(classes.len(), n, "one class per row");
    let per: Vec<Option<Scores>> = (0..n)
        .into_par_iter()
        .map(|q| score_query(q, classes, |i| d.get(q, i)))
        .collect();
    let scored: Vec<Scores> = per.iter().flatten().cloned().collect();
    let (confused, first_wrong) = confusions(d, classes);
    let mut by_class: BTreeMap<String, Vec<Scores>> = BTreeMap::new();
    for (q, s) in per.iter().enumerate() {
        if let Some(s) = s {
            by_class
                .entry(classes[q].clone())
                .or_default()
                .push(s.clone());
        }
    }
    Evaluation {
        all: average(&scored),
        dunn: dunn(d, classes),
        recall: RECALL.to_vec(),
        classes: by_class
            .into_iter()
            .map(|(c, v)| (c, average(&v)))
            .collect(),
        skipped_singletons: per.iter().filter(|s| s.is_none()).count(),
        confused,
        first_wrong,
    }
}

/// Dunn index: the smallest distance between shapes of different classes over the largest
/// distance between shapes of one class (infinite when no class has two members).
pub fn dunn(d: &DistanceMatrix, classes: &[String]) -> f64 {
    let n = d.n();
    let (mut inter, mut intra) = (f64::INFINITY, 0.0f64);
    for i in 0..n {
        for j in i + 1..n {
            let x = d.get(i, j);
            if classes[i] == classes[j] {
                intra = intra.max(x);
            } else {
                inter = inter.min(x);
            }
        }
    }
    if intra > 0.0 {
        inter / intra
    } else {
        f64::INFINITY
    }
}

/// Writes a labelled CSV: a header `path,<labels...>`, then one row per label.
pub fn write_csv(d: &DistanceMatrix, w: &mut impl Write) -> io::Result<()> {
    let mut out = csv::Writer::from_writer(w);
    let mut header = vec!["path".to_string()];
    header.extend(d.labels.iter().cloned());
    out.write_record(&header)?;
    for (i, l) in d.labels.iter().enumerate() {
        let mut row = vec![l.clone()];
        row.extend((0..d.n()).map(|j| format!("{:?}", d.get(i, j))));
        out.write_record(&row)?;
    }
    out.flush()
}

/// Reads a labelled CSV written by [`write_csv`].
pub fn read_csv(path: &Path) -> io::Result<DistanceMatrix> {
    let bad = |m: String| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}: {m}", path.display()),
        )
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let labels: Vec<String> = r
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .skip(1)
        .map(str::to_string)
        .collect();
    let n = labels.len();
    let mut values = Vec::with_capacity(n * n);
    for (i, row) in r.records().enumerate() {
        let row = row.map_err(|e| bad(e.to_string()))?;
        if row.len() != n + 1 || row.get(0) != Some(labels.get(i).map(String::as_str).unwrap_or(""))
        {
            return Err(bad(format!("row {} does not match the header", i + 1)));
        }
        for v in row.iter().skip(1) {
            values.push(
                v.parse::<f64>()
                    .map_err(|_| bad(format!("bad number {v:?}")))?,
            );
        }
    }
    if values.len() != n * n {
        return Err(bad(format!("expected {n} rows")));
    }
    Ok(DistanceMatrix { labels, values })
}

/// Reads a matrix written by `wdd matrix`: a labelled `.csv`, or a `.npy` with its labels in
/// the `.paths.txt` beside it; any other extension is refused by name.
pub fn read_matrix(path: &Path) -> io::Result<DistanceMatrix> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let with_path = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    match ext.as_deref() {
        Some("csv") => read_csv(path),
        Some("npy") => {
            let labels_path = path.with_extension("paths.txt");
            let labels: Vec<String> = std::fs::read_to_string(&labels_path)
                .map_err(|e| {
                    io::Error::new(
                        e.kind(),
                        format!(
                            "{}: the labels of {} ({e})",
                            labels_path.display(),
                            path.display()
                        ),
                    )
                })?
                .lines()
                .map(str::to_string)
                .collect();
            let values = read_npy(&mut io::BufReader::new(
                std::fs::File::open(path).map_err(with_path)?,
            ))
            .map_err(with_path)?;
            if values.len() != labels.len() * labels.len() {
                return Err(with_path(io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!(
                        "{} values for the {} labels of {}",
                        values.len(),
                        labels.len(),
                        labels_path.display()
                    ),
                )));
            }
            Ok(DistanceMatrix { labels, values })
        }
        _ => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}: not a matrix file (wdd matrix writes .csv or .npy)",
                path.display()
            ),
        )),
    }
}

/// The first label that occurs twice.
pub fn first_duplicate(labels: &[String]) -> Option<&str> {
    let mut seen = std::collections::HashSet::new();
    labels
        .iter()
        .find(|l| !seen.insert(l.as_str()))
        .map(String::as_str)
}

/// Writes an `n x n` little-endian `f64` NumPy array (`numpy.load` reads it).
pub fn write_npy(d: &DistanceMatrix, w: &mut impl Write) -> io::Result<()> {
    let n = d.n();
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({n}, {n}), }}");
    // Magic (6) + version (2) + header length (2) + header, padded with spaces to 64, then '\n'.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    w.write_all(b"\x93NUMPY\x01\x00")?;
    w.write_all(&(header.len() as u16).to_le_bytes())?;
    w.write_all(header.as_bytes())?;
    for v in &d.values {
        w.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

/// Reads a square `<f8` C-order `.npy` written by [`write_npy`] (labels are not stored).
pub fn read_npy(r: &mut impl Read) -> io::Result<Vec<f64>> {
    let bad = |m: &str| io::Error::new(io::ErrorKind::InvalidData, m.to_string());
    let mut head = [0u8; 10];
    r.read_exact(&mut head)?;
    if &head[..6] != b"\x93NUMPY" || head[6] != 1 {
        return Err(bad("not a version-1 .npy file"));
    }
    let len = u16::from_le_bytes([head[8], head[9]]) as usize;
    let mut h = vec![0u8; len];
    r.read_exact(&mut h)?;
    let h = String::from_utf8_lossy(&h);
    if !h.contains("'<f8'") || !h.contains("'fortran_order': False") {
        return Err(bad("expected little-endian f64 in C order"));
    }
    let mut body = Vec::new();
    r.read_to_end(&mut body)?;
    Ok(body
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(labels: &[&str], rows: &[&[f64]]) -> DistanceMatrix {
        DistanceMatrix {
            labels: labels.iter().map(|s| s.to_string()).collect(),
            values: rows.iter().flat_map(|r| r.iter().copied()).collect(),
        }
    }
    fn cls(c: &[&str]) -> Vec<String> {
        c.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn a_subset_keeps_its_rows_and_columns_in_order() {
        let d = m(
            &["a", "b", "c"],
            &[&[0.0, 1.0, 2.0], &[1.0, 0.0, 3.0], &[2.0, 3.0, 0.0]],
        );
        let s = d.subset(&[2, 0]);
        assert_eq!(s, m(&["c", "a"], &[&[0.0, 2.0], &[2.0, 0.0]]));
        assert_eq!(d.subset(&[0, 1, 2]), d);
    }

    #[test]
    fn perfect_ranking_scores_one() {
        // Two tight classes far apart.
        let d = m(
            &["a1", "a2", "a3", "b1", "b2", "b3"],
            &[
                &[0.0, 1.0, 1.0, 9.0, 9.0, 9.0],
                &[1.0, 0.0, 1.0, 9.0, 9.0, 9.0],
                &[1.0, 1.0, 0.0, 9.0, 9.0, 9.0],
                &[9.0, 9.0, 9.0, 0.0, 1.0, 1.0],
                &[9.0, 9.0, 9.0, 1.0, 0.0, 1.0],
                &[9.0, 9.0, 9.0, 1.0, 1.0, 0.0],
            ],
        );
        let e = evaluate(&d, &cls(&["a", "a", "a", "b", "b", "b"]));
        assert_eq!(
            (e.all.nn, e.all.ft, e.all.st, e.all.dcg),
            (1.0, 1.0, 1.0, 1.0)
        );
        assert!(e.all.pr.iter().all(|p| *p == 1.0));
        assert_eq!(e.dunn, 9.0);
        // E: 2 hits in the first 32 of 5 results: P = 2/5, R = 1.
        assert!((e.all.e - 2.0 * 0.4 / 1.4).abs() < 1e-12);
    }

    #[test]
    fn reversed_ranking_by_hand() {
        // Query 0's class mate is the farthest of three others: ranks 1..3 = b, c, a2.
        let d = m(
            &["a1", "a2", "b", "c"],
            &[
                &[0.0, 3.0, 1.0, 2.0],
                &[3.0, 0.0, 2.0, 1.0],
                &[1.0, 2.0, 0.0, 5.0],
                &[2.0, 1.0, 5.0, 0.0],
            ],
        );
        let classes = cls(&["a", "a", "b", "c"]);
        let q = score_query(0, &classes, |i| d.get(0, i)).unwrap();
        assert_eq!((q.nn, q.ft, q.st), (0.0, 0.0, 0.0));
        // DCG: hit at rank 3 -> 1/log2(3), ideal 1.
        assert!((q.dcg - 1.0 / 3f64.log2()).abs() < 1e-12);
        // Precision at the one relevant item: 1/3, for every recall level.
        assert!(q.pr.iter().all(|p| (p - 1.0 / 3.0).abs() < 1e-12));
        // Singleton classes b and c are skipped.
        let e = evaluate(&d, &classes);
        assert_eq!(e.skipped_singletons, 2);
        assert_eq!(e.all.queries, 2);
        // Dunn: min inter 1 (a1-b) over max intra 3.
        assert!((e.dunn - 1.0 / 3.0).abs() < 1e-12);
        // What got confused: a1's first tier (one answer) is b, a2's is c; both first wrong
        // answers are nearest neighbours.
        let pairs: Vec<(&str, &str, usize)> = e
            .confused
            .iter()
            .map(|c| (c.a.as_str(), c.b.as_str(), c.count))
            .collect();
        assert_eq!(pairs, [("a", "b", 1), ("a", "c", 1)]);
        let first: Vec<(&str, usize, &str)> = e
            .first_wrong
            .iter()
            .map(|f| (f.query.as_str(), f.rank, f.answer.as_str()))
            .collect();
        assert_eq!(first, [("a1", 1, "b"), ("a2", 1, "c")]);
        assert_eq!(e.first_wrong[0].distance, 1.0);
        // A perfect ranking confuses nothing; its first wrong answers come after the class.
        let p = m(
            &["a1", "a2", "b1", "b2"],
            &[
                &[0.0, 1.0, 5.0, 6.0],
                &[1.0, 0.0, 5.0, 6.0],
                &[5.0, 5.0, 0.0, 1.0],
                &[6.0, 6.0, 1.0, 0.0],
            ],
        );
        let e = evaluate(&p, &cls(&["a", "a", "b", "b"]));
        assert!(e.confused.is_empty());
        assert!(e.first_wrong.iter().all(|f| f.rank == 2));
    }

    #[test]
    fn ties_are_broken_by_collection_order() {
        let classes = cls(&["a", "b", "a"]);
        // From query 0, items 1 and 2 tie: item 1 (other class) comes first.
        let q = score_query(0, &classes, |_| 1.0).unwrap();
        assert_eq!(q.nn, 0.0);
        assert_eq!(q.st, 1.0);
    }

    #[test]
    fn csv_and_npy_round_trip() {
        let d = m(&["x, y", "z"], &[&[0.0, 0.1 + 0.2], &[0.1 + 0.2, 0.0]]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.csv");
        write_csv(&d, &mut std::fs::File::create(&p).unwrap()).unwrap();
        assert_eq!(read_csv(&p).unwrap(), d);
        let mut buf = Vec::new();
        write_npy(&d, &mut buf).unwrap();
        assert_eq!(buf.len() % 8, 0);
        assert_eq!((10 + u16::from_le_bytes([buf[8], buf[9]]) as usize) % 64, 0);
        assert_eq!(read_npy(&mut &buf[..]).unwrap(), d.values);
    }
}
