//! The histogram's tests: every build against the direct pairs and against each other,
//! the one-pass bracket, cancellation, dispatch.

use super::probe::farthest_pairs_probe;
use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_embedding(n: usize, dim: usize, seed: u64) -> Embedding {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Embedding {
        n,
        dim,
        data: (0..n * dim)
            .map(|_| rng.gen::<f64>())
            .collect::<Vec<_>>()
            .into(),
        weights: vec![1.0; dim],
    }
}

/// The corners of a simplex, jittered by 1e-4: every distance is `sqrt 2` to within 1e-4,
/// so the minimum is thousands of bins from zero and single-precision `t` is off by a
/// sizeable part of a bin.
fn simplex(n: usize, seed: u64) -> Embedding {
    let mut emb = random_embedding(n, n, seed);
    let mut data = emb.data.to_vec();
    for (i, v) in data.iter_mut().enumerate() {
        *v = if i % (n + 1) == 0 { 1.0 } else { 0.0 } + 1e-4 * (*v - 0.5);
    }
    emb.data = data.into();
    emb
}

/// The builds this processor runs. For each of the others, asserts that running it is
/// refused with the missing feature named, by the pass itself and through the parameters,
/// so that a test over the builds never passes silently where one cannot run.
fn runnable_kernels() -> Vec<Kernel> {
    let emb = random_embedding(50, 3, 1);
    let mut ran = Vec::new();
    for (k, choice) in Kernel::ALL.into_iter().zip([
        KernelChoice::Portable,
        KernelChoice::Avx2,
        KernelChoice::Avx512,
        KernelChoice::Amx,
    ]) {
        let params = HistogramParams {
            kernel: choice,
            ..Default::default()
        };
        match k.check() {
            Ok(()) => {
                assert_eq!(choice.resolve(), Ok(k));
                ran.push(k)
            }
            Err(e) => {
                assert!(
                    matches!(e, HistogramError::KernelUnavailable { kernel, .. } if kernel == k.name()),
                    "{e}"
                );
                assert_eq!(exact(&emb, &params, true, k).unwrap_err(), e);
                assert_eq!(histogram(&emb, &params).unwrap_err(), e);
                eprintln!("{}: not run on this processor: {e}", k.name());
            }
        }
    }
    eprintln!(
        "kernels run: {}",
        ran.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
    );
    ran
}

/// What this processor runs is consistent (each build's features imply the slower
/// builds'; `auto` is the fastest, which is AVX-512's certified pass where AMX is there too),
/// and, where CI runs the tests as another processor
/// (`qemu-x86_64 -cpu MODEL`), is what that model must run: `WDD_EXPECT_KERNELS`.
#[test]
fn dispatch_matches_the_processor() {
    let ran: Vec<&str> = runnable_kernels().iter().map(|k| k.name()).collect();
    let prefix: Vec<&str> = Kernel::ALL[..ran.len()].iter().map(|k| k.name()).collect();
    assert_eq!(
        ran, prefix,
        "a build ran without the slower builds' features"
    );
    let fastest = ran.iter().rev().find(|k| **k != "amx").unwrap();
    assert_eq!(KernelChoice::Auto.resolve().unwrap().name(), *fastest);
    let emb = random_embedding(120, 4, 2);
    let h = histogram(&emb, &HistogramParams::default()).unwrap();
    assert_eq!(h.kernel, Some(Kernel::best()));
    match std::env::var("WDD_EXPECT_KERNELS") {
        Ok(expect) => assert_eq!(ran.join(","), expect),
        Err(_) => eprintln!("WDD_EXPECT_KERNELS not set: checked consistency only"),
    }
    assert_eq!("avx2".parse::<KernelChoice>(), Ok(KernelChoice::Avx2));
    assert!("sse9".parse::<KernelChoice>().unwrap_err().contains("sse9"));
}

#[test]
fn exact_tiles_agree_with_direct_pairs() {
    let emb = random_embedding(157, 7, 3);
    let params = HistogramParams {
        tile: 512,
        ..Default::default()
    };
    let h = histogram(&emb, &params).unwrap();
    let d = all_distances(&emb);
    assert_eq!(h.stats.n_pairs as usize, d.len());
    let min = d.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = d.iter().cloned().fold(0.0, f64::max);
    assert!((h.stats.min - min).abs() < 1e-7 && (h.stats.max - max).abs() < 1e-9);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
    // Within 1e-9 for the f64 Gram builds. The certified builds' moments are those of the
    // embedding rounded to f32, summed a block at a time in f32 (`certified.rs`): over 30
    // random clouds (dimension 7 to 87) the mean was within 1.6e-8 and the std within 1.6e-6,
    // as `s2 / n - mean^2` cancels (here 2e-9 and 3e-8).
    let (rel, rel_std) = if matches!(h.kernel, Some(Kernel::Avx2 | Kernel::Avx512)) {
        (3e-8, 3e-6)
    } else {
        (1e-9, 2e-9)
    };
    assert!(
        (h.stats.mean - mean).abs() < rel * mean,
        "{} vs {mean}",
        h.stats.mean
    );
    assert!(
        (h.stats.std - std).abs() < rel_std * std,
        "{} vs {std}",
        h.stats.std
    );
    let f = h.cdf();
    assert_eq!(f.len(), 100);
    assert_eq!(*f.last().unwrap(), 1.0);
    let delta = (max - min) / 99.0;
    for (i, fi) in f.iter().enumerate() {
        let edge = min + i as f64 * delta;
        let direct = d.iter().filter(|&&x| x <= edge).count() as f64 / d.len() as f64;
        // Pairs within rounding of an edge may fall either side.
        assert!(
            (fi - direct).abs() <= 2.0 / d.len() as f64,
            "F_{i}: {fi} vs {direct}"
        );
    }
    // Tile size changes nothing.
    let h2 = histogram(
        &emb,
        &HistogramParams {
            tile: 16,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(h2.counts, h.counts);
}

/// A random cloud in which every third row has a near-duplicate next to it (single-precision
/// Gram distances of those pairs cancel). `n` must be a multiple of 3.
fn near_duplicates(n: usize, dim: usize, seed: u64) -> Embedding {
    let mut emb = random_embedding(n, dim, seed);
    let mut data = emb.data.to_vec();
    for p in (0..n).step_by(3) {
        for c in 0..dim {
            data[(p + 1) * dim + c] = data[p * dim + c] + 1e-6 * c as f64;
        }
    }
    emb.data = data.into();
    emb
}

/// A spread-out cloud (40 dimensions) with its two closest points far apart in vertex order
/// (in different tiles, so no near tile holds them) and 0.1 apart along every coordinate
/// (dozens of points lie between them along any axis, more than the closest-pair probe's
/// window): the guessed minimum misses.
fn close_pair_across_tiles() -> Embedding {
    let mut emb = random_embedding(400, 40, 9);
    let mut data = emb.data.to_vec();
    for c in 0..40 {
        data[350 * 40 + c] = data[3 * 40 + c] + 0.1;
    }
    emb.data = data.into();
    emb
}

/// A random cloud whose coordinate `k` is scaled by `exp(-k / 6)`, as heat-filtered
/// embeddings fall off: the certified builds leave the smallest coordinates out of their
/// product and bound what that changes.
fn falling(n: usize, dim: usize, seed: u64) -> Embedding {
    let mut emb = random_embedding(n, dim, seed);
    let data: Vec<f64> = emb
        .data
        .iter()
        .enumerate()
        .map(|(i, v)| (v - 0.5) * (-((i % dim) as f64) / 6.0).exp())
        .collect();
    emb.data = data.into();
    emb
}

/// [`lattice`] in its first coordinate, with row 100 moved to 100.5 and rows 100 and 102
/// given the same second coordinate, whose energy is 0.8 of what the certified builds may
/// leave out of their product (`6.02 u` of the total; a third coordinate is zero). Their
/// Gram distance without it is `sqrt(2.25 + 2 s^2)` = 2.2, a bin beyond the true 1.5, so the
/// bound must send that pair to be recomputed.
fn lattice_with_tails(n: usize) -> Embedding {
    let total: f64 = (0..n).map(|i| (i * i) as f64).sum();
    let s2 = 0.4 * 6.02 * f64::from(f32::EPSILON) / 2.0 * total;
    let mut data = vec![0.0; n * 3];
    for i in 0..n {
        data[i * 3] = i as f64;
    }
    data[100 * 3] = 100.5;
    data[100 * 3 + 1] = s2.sqrt();
    data[102 * 3 + 1] = s2.sqrt();
    Embedding {
        n,
        dim: 3,
        data: data.into(),
        weights: vec![1.0; 3],
    }
}

fn lattice(n: usize) -> Embedding {
    Embedding {
        n,
        dim: 1,
        data: (0..n).map(|i| i as f64).collect::<Vec<_>>().into(),
        weights: vec![1.0],
    }
}

/// One pass gives exactly the counts of two, where the guess holds, where it misses, and
/// where every pair sits on an edge.
#[test]
fn one_pass_equals_two_passes() {
    let cases = [
        (random_embedding(700, 5, 1), 64, 99),
        (random_embedding(1000, 12, 2), 512, 99),
        (random_embedding(333, 3, 3), 16, 7),
        // Integer distances 1..=N-1 on bins of width 1: every pair lies on an edge.
        (lattice(300), 32, 298),
        (lattice(300), 512, 298),
    ];
    let mut one_pass_seen = 0;
    for (emb, tile, bins) in cases {
        let params = HistogramParams {
            tile,
            bins,
            ..Default::default()
        };
        let (one, single) = exact(&emb, &params, true, Kernel::best()).unwrap();
        let (two, forced) = exact(&emb, &params, false, Kernel::best()).unwrap();
        assert!(!forced);
        assert_eq!(one, two, "tile {tile}, bins {bins}");
        one_pass_seen += single as usize;
    }
    assert!(
        one_pass_seen >= 3,
        "the one-pass path was taken {one_pass_seen} times"
    );
    // Tiles of 112 rows in single precision: the near tiles shifted by half a tile must
    // start on the fused kernel's 16-row panels (they did not: it read other rows).
    let params = HistogramParams {
        tile: 100,
        precision: Precision::F32,
        ..Default::default()
    };
    let emb = random_embedding(1000, 30, 6);
    let (one, _) = exact(&emb, &params, true, Kernel::best()).unwrap();
    let (two, _) = exact(&emb, &params, false, Kernel::best()).unwrap();
    assert_eq!(one, two);
}

/// The guess misses when the closest pair is in no diagonal tile: two points placed
/// together in different tiles of a spread-out cloud.
#[test]
fn a_missed_guess_falls_back_to_the_exact_bracket() {
    let emb = close_pair_across_tiles();
    let params = HistogramParams {
        tile: 64,
        ..Default::default()
    };
    let (h, single) = exact(&emb, &params, true, Kernel::best()).unwrap();
    assert!(!single, "the provisional bracket cannot have held");
    assert!(
        (h.stats.min - 0.1 * 40f64.sqrt()).abs() < 1e-9,
        "{}",
        h.stats.min
    );
    let d = all_distances(&emb);
    let delta = (h.stats.max - h.stats.min) / 99.0;
    let f = h.cdf();
    for (i, fi) in f.iter().enumerate() {
        let edge = h.stats.min + i as f64 * delta;
        let direct = d.iter().filter(|&&x| x <= edge).count() as f64 / d.len() as f64;
        assert!((fi - direct).abs() <= 2.0 / d.len() as f64, "F_{i}");
    }
}

/// Two points nearly on top of each other but far apart in vertex order (different tiles):
/// the closest-pair probe finds them, so the guess holds and one pass suffices.
#[test]
fn the_closest_pair_probe_finds_pairs_far_apart_in_vertex_order() {
    let mut emb = random_embedding(400, 4, 9);
    let mut data = emb.data.to_vec();
    for c in 0..4 {
        data[350 * 4 + c] = data[3 * 4 + c] + 1e-4;
    }
    emb.data = data.into();
    for precision in [Precision::F64, Precision::F32] {
        let params = HistogramParams {
            tile: 64,
            precision,
            ..Default::default()
        };
        let (h, single) = exact(&emb, &params, true, Kernel::best()).unwrap();
        assert!(single, "{precision:?}: the probe missed the closest pair");
        assert!((h.stats.min - 2e-4).abs() < 1e-9, "{}", h.stats.min);
    }
}

#[test]
fn a_nan_anywhere_is_an_error() {
    for at in [0, 5, 333, 699] {
        let mut emb = random_embedding(700, 5, 4);
        let mut data = emb.data.to_vec();
        data[at * 5 + 2] = f64::NAN;
        emb.data = data.into();
        let params = HistogramParams {
            tile: 64,
            ..Default::default()
        };
        assert_eq!(
            histogram(&emb, &params),
            Err(HistogramError::NonFinite),
            "{at}"
        );
    }
}

/// Rows 1e-9 apart: the Gram form loses every digit of their distance even in `f64` (its
/// square is 1e-15 of the norms), so every build recomputes such pairs directly and reports
/// the true closest distance (the Gram form's was noise, often 0).
#[test]
fn the_closest_distance_survives_cancellation_in_every_build() {
    let (n, dim) = (300, 20);
    let mut emb = random_embedding(n, dim, 3);
    let mut data = emb.data.to_vec();
    for p in (0..n).step_by(3) {
        for c in 0..dim {
            data[(p + 1) * dim + c] = data[p * dim + c] + 1e-9 * (c + 1) as f64;
        }
    }
    emb.data = data.into();
    let direct = direct_histogram(&emb, 99);
    for kernel in runnable_kernels() {
        for precision in [Precision::F64, Precision::F32] {
            let params = HistogramParams {
                precision,
                ..Default::default()
            };
            let (h, _) = exact(&emb, &params, true, kernel).unwrap();
            let what = format!("{kernel:?} {precision:?}");
            let min = direct.stats.min;
            assert!(
                (h.stats.min - min).abs() <= 1e-6 * min,
                "{what}: {} against {min}",
                h.stats.min
            );
            if precision.is_f64() {
                assert_eq!(h.counts, direct.counts, "{what}");
            }
        }
    }
}

/// Single precision stays within 1e-4 of double everywhere, including clouds with very
/// close pairs (where the Gram trick cancels and pairs are recomputed in f64), and a NaN
/// is still an error.
#[test]
fn f32_curves_are_within_1e4_of_f64() {
    let close = near_duplicates(900, 20, 5);
    for (emb, tile) in [(random_embedding(1000, 30, 6), 128), (close, 100)] {
        let p64 = HistogramParams {
            tile,
            ..Default::default()
        };
        let p32 = HistogramParams {
            precision: Precision::F32,
            ..p64.clone()
        };
        let (a, b) = (
            histogram(&emb, &p64).unwrap(),
            histogram(&emb, &p32).unwrap(),
        );
        let worst = a
            .cdf()
            .iter()
            .zip(b.cdf())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-4, "F differs by {worst}");
        assert!((a.stats.min - b.stats.min).abs() <= 1e-5 * a.stats.max);
        assert!((a.stats.max - b.stats.max).abs() <= 1e-6 * a.stats.max);
        assert!((a.stats.mean - b.stats.mean).abs() <= 1e-6 * a.stats.mean);
    }
    let mut bad = random_embedding(300, 4, 7);
    let mut data = bad.data.to_vec();
    data[77] = f64::NAN;
    bad.data = data.into();
    let p32 = HistogramParams {
        precision: Precision::F32,
        tile: 64,
        ..Default::default()
    };
    assert_eq!(histogram(&bad, &p32), Err(HistogramError::NonFinite));
    // The default's cache key parameters are those of earlier versions.
    assert_eq!(
        HistogramParams::default().effective(),
        serde_json::json!({"bins": 99, "pairs": {"mode": "exact"}})
    );
    assert_ne!(p32.effective(), HistogramParams::default().effective());
}

/// Every build of the pass (portable, AVX2, fused AVX-512, as far as this processor runs
/// them) gives the same counts, in both precisions, in one pass or two: clouds of several
/// sizes and dimensions (the default's 99 too), tiles that are not multiples of the fused
/// kernels' blocks, a lattice whose pairs all sit on edges (and one with a pair that the
/// certified builds' products see only in part), a cloud whose coordinates fall off as
/// heat-filtered ones do, near-duplicate rows (cancelled single-precision Gram distances), a
/// cloud whose provisional bracket misses, and one whose distances all lie within 1e-4 of
/// each other.
#[test]
fn every_kernel_gives_the_same_histogram() {
    let (close, missed) = (near_duplicates(702, 20, 5), close_pair_across_tiles());
    let cases = [
        (random_embedding(157, 7, 3), 512, 99),
        (random_embedding(1000, 30, 6), 100, 99),
        (random_embedding(333, 3, 3), 16, 7),
        (random_embedding(517, 99, 8), 512, 99),
        (random_embedding(1000, 9, 11), 512, 99),
        (lattice(300), 32, 298),
        (lattice_with_tails(300), 32, 298),
        (falling(700, 99, 12), 64, 99),
        (close, 64, 99),
        (missed, 64, 99),
        (simplex(200, 4), 64, 99),
    ];
    let kernels = runnable_kernels();
    assert!(kernels.contains(&Kernel::best()));
    for (emb, tile, bins) in cases {
        let direct = direct_histogram(&emb, bins);
        for precision in [Precision::F64, Precision::F32] {
            let params = HistogramParams {
                tile,
                bins,
                precision,
                ..Default::default()
            };
            // The portable build's two runs are the reference, and its own rows below (run
            // once: emulated processors in CI make every pass count).
            let two_passes = exact(&emb, &params, false, Kernel::Portable).unwrap();
            let one_pass_run = exact(&emb, &params, true, Kernel::Portable).unwrap();
            let (reference, plain_one_pass) = (&two_passes.0, one_pass_run.1);
            let close_to = |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * b.abs().max(1e-300);
            for &kernel in &kernels {
                // The AMX and AVX2 f64 passes certify the counts and extremes of the
                // distances computed directly in f64 (more accurate than the Gram form for
                // close pairs); their moments are those of their low-precision products
                // (six-part bf16, or f32), summed in f64.
                let (reference, rel) = match (kernel, precision) {
                    // AMX: within 1e-11 and 1e-9 measured on its machine. AVX2: the moments
                    // of the embedding rounded to f32, up to 4.6e-9 (mean) and 8.4e-9 (std)
                    // off on these clouds of 157 to 1000 points (the rounding of each
                    // point's coordinates averages out over more points).
                    (Kernel::Amx, Precision::F64) => (&direct, 1e-9),
                    (Kernel::Avx2 | Kernel::Avx512, Precision::F64) => (&direct, 1e-8),
                    (_, Precision::F64) => (reference, 1e-12),
                    (_, Precision::F32) => (reference, 1e-6),
                };
                let std_rel = match (kernel, precision) {
                    (Kernel::Avx2 | Kernel::Avx512, Precision::F64) => 2.0 * rel,
                    _ => 10.0 * rel,
                };
                // Extremes from the Gram form in f64 or directly: equal to 1e-12 of the
                // largest.
                let extreme = |a: f64, b: f64| (a - b).abs() <= 1e-12 * reference.stats.max;
                for one_pass in [true, false] {
                    let failed = super::exact::CERTIFICATE_FAILED.with(|c| c.get());
                    let (h, single) = match (kernel, one_pass) {
                        (Kernel::Portable, true) => one_pass_run.clone(),
                        (Kernel::Portable, false) => two_passes.clone(),
                        _ => exact(&emb, &params, one_pass, kernel).unwrap(),
                    };
                    // Every build's bracket guess holds where the portable one does (the
                    // certified ones take theirs from f32 products and f64 recomputes).
                    if one_pass {
                        assert_eq!(
                            single, plain_one_pass,
                            "{kernel:?} {precision:?} n {}",
                            emb.n
                        );
                    }
                    // The certified passes ran as such: their certificate held (each of these
                    // clouds has its extreme pairs inside the thresholds).
                    assert_eq!(
                        super::exact::CERTIFICATE_FAILED.with(|c| c.get()),
                        failed,
                        "certificate failed: {kernel:?} {precision:?} n {}",
                        emb.n
                    );
                    let what = format!(
                        "{kernel:?} {precision:?} n {} tile {tile} one_pass {one_pass} {single}",
                        emb.n
                    );
                    assert_eq!(h.counts, reference.counts, "{what}");
                    assert!(extreme(h.stats.min, reference.stats.min), "{what}");
                    assert!(extreme(h.stats.max, reference.stats.max), "{what}");
                    assert!(close_to(h.stats.mean, reference.stats.mean, rel), "{what}");
                    // The standard deviation comes from the sums of d and d^2: the rounding
                    // of each d (1e-16 or 1e-7) grows by (mean / std)^2 (1e9 for the simplex).
                    // The certified AVX2 pass's sum of squares is exact and its mean within
                    // `rel` (`certified.rs`): its std is off by about that times
                    // (mean / std)^2, which leaves it unchecked on the simplex.
                    let unit = match (kernel, precision) {
                        (Kernel::Avx2 | Kernel::Avx512, Precision::F64) => rel,
                        (_, Precision::F64) => 1e-14,
                        (_, Precision::F32) => 1e-6,
                    };
                    let cond = (reference.stats.mean / reference.stats.std).powi(2);
                    assert!(
                        close_to(h.stats.std, reference.stats.std, std_rel + unit * cond),
                        "{what}"
                    );
                    // The mean axis divides by the mean of the curve's own distribution, from
                    // the counts and extremes, so it follows those, not the pass's moments;
                    // and that mean is within half a bin of the pairs' mean.
                    if precision == Precision::F64 {
                        let axis = crate::curve::Axis::Mean;
                        let (a, b) = (
                            crate::curve::curve(&h, axis),
                            crate::curve::curve(reference, axis),
                        );
                        assert_eq!(a.f, b.f, "{what}");
                        assert!(
                            a.x.iter()
                                .zip(&b.x)
                                .all(|(p, q)| (p - q).abs() <= 1e-11 * q.abs().max(1.0)),
                            "{what}: {:?} {:?}",
                            a.x,
                            b.x
                        );
                        let delta = (h.stats.max - h.stats.min) / bins as f64;
                        let m = crate::curve::cdf_mean(h.stats.min, delta, &h.cdf());
                        assert!((m - direct.stats.mean).abs() <= 0.5 * delta, "{what}");
                    }
                }
            }
        }
    }
}

/// A cloud whose rows are all the same point: every distance is 0 (one bin), on every build,
/// and the farthest-pairs probe, for which every pair ties, keeps none of the ties.
#[test]
fn a_cloud_of_one_point_repeated() {
    let row = [0.3, -0.2, 0.7, 0.1, 0.5];
    let emb = Embedding {
        n: 3000,
        dim: row.len(),
        data: row
            .iter()
            .copied()
            .cycle()
            .take(3000 * row.len())
            .collect::<Vec<_>>()
            .into(),
        weights: vec![1.0; row.len()],
    };
    for kernel in runnable_kernels() {
        let (h, _) = exact(&emb, &HistogramParams::default(), true, kernel).unwrap();
        assert_eq!(h.counts.iter().sum::<u64>(), 3000 * 2999 / 2, "{kernel:?}");
        assert_eq!(h.counts[0], 3000 * 2999 / 2, "{kernel:?}");
        assert!(h.stats.max.abs() < 1e-12, "{kernel:?}");
    }
    let norms = vec![row.iter().map(|v| v * v).sum::<f64>(); emb.n];
    let x = MatRef::from_row_major_slice(&emb.data, emb.n, emb.dim);
    let best = farthest_pairs_probe(x, &norms, 0.0, usize::MAX).unwrap();
    // One pair per block of 2048 columns, not the 3000 x 64 ties.
    assert!(best.len() <= emb.n.div_ceil(2048), "{}", best.len());
}

/// The histogram of [`all_distances`], binned in `f64` (moments from the same distances).
fn direct_histogram(emb: &Embedding, bins: usize) -> PairHistogram {
    let d = all_distances(emb);
    let (min, max) = d
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let bin = Binning::new(min, max, bins);
    let mut counts = vec![0u64; bins + 1];
    d.iter().for_each(|&v| counts[bin.index(v)] += 1);
    let total = d.len() as f64;
    let mean = d.iter().sum::<f64>() / total;
    let var = d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / total;
    PairHistogram {
        counts,
        stats: DistanceStats {
            n_pairs: d.len() as u64,
            min,
            max,
            mean,
            std: var.sqrt(),
        },
        sample: None,
        kernel: None,
    }
}

/// The rounding-free bin and edge distance agree with `ceil` and `round` everywhere that
/// matters: on and beside whole numbers, halves, below zero, past the top, NaN.
#[test]
fn truncation_bins_equal_ceil_and_round() {
    let mut ts = vec![
        f64::NAN,
        -1e300,
        1e300,
        -0.0,
        0.0,
        99.0,
        100.0,
        3e9 + 0.5,
        1e16,
    ];
    for i in -3..103 {
        for dt in [-0.5, -1e-9, -1e-15, 0.0, 1e-15, 1e-9, 0.25, 0.5] {
            ts.push(i as f64 + dt);
        }
    }
    let guards = [0.0, 1e-9, 1e-6, 1e-4, 0.3];
    for &t in &ts {
        // The bin is `ceil` clamped (NaN to 0); a pair is near exactly when within the guard
        // of a whole number and of `[0, top]`.
        let want = if t.is_nan() {
            0
        } else {
            t.ceil().clamp(0.0, 99.0) as u32
        };
        let e = (t - t.round_ties_even()).abs();
        for guard in guards {
            let near = e < guard && t > -guard && t < 99.0 + guard;
            assert_eq!(bin_near(t, 99.0, guard), (want, near), "{t} {guard}");
        }
        let t32 = t as f32;
        let want = if t32.is_nan() {
            0
        } else {
            t32.ceil().clamp(0.0, 99.0) as u32
        };
        let e = (t32 - t32.round_ties_even()).abs();
        for guard in guards.map(|g| g as f32) {
            let near = e < guard && t32 > -guard && t32 < 99.0 + guard;
            assert_eq!(bin_near32(t32, 99.0, guard), (want, near), "{t32} {guard}");
        }
    }
}

#[test]
fn dkw_pair_count() {
    assert_eq!(dkw_pairs(1e-3, 1e-3), 3_800_452);
    assert_eq!(dkw_pairs(0.1, 0.05), 185);
}

/// Masses that grow with the first coordinate, so that area weights move the distribution.
fn lopsided_masses(emb: &Embedding) -> Vec<f64> {
    (0..emb.n)
        .map(|p| 0.1 + 4.0 * emb.row(p)[0].powi(2))
        .collect()
}

/// The CDF of the pair distances with pair `(p, q)` weighing `m_p m_q`, at `t`, directly.
fn weighted_cdf(emb: &Embedding, mass: &[f64], t: &[f64]) -> Vec<f64> {
    let (mut below, mut total) = (vec![0.0; t.len()], 0.0);
    for p in 0..emb.n {
        for q in p + 1..emb.n {
            let d = emb
                .row(p)
                .iter()
                .zip(emb.row(q))
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt();
            let w = mass[p] * mass[q];
            total += w;
            for (b, &t) in below.iter_mut().zip(t) {
                if d <= t {
                    *b += w;
                }
            }
        }
    }
    below.iter().map(|b| b / total).collect()
}

fn ecdf(d: &mut [f64], t: &[f64]) -> Vec<f64> {
    d.sort_by(f64::total_cmp);
    t.iter()
        .map(|t| d.partition_point(|x| x <= t) as f64 / d.len() as f64)
        .collect()
}

fn sup(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Area-weighted draws are within the DKW bound of the weighted CDF (computed pair by pair),
/// for several seeds, while uniform draws are not: the weights matter and are honoured.
#[test]
fn area_weighted_draws_are_within_the_dkw_bound_of_the_weighted_cdf() {
    let emb = random_embedding(300, 5, 21);
    let mass = lopsided_masses(&emb);
    let t: Vec<f64> = (0..=200).map(|i| 2.2 * i as f64 / 200.0).collect();
    let exact = weighted_cdf(&emb, &mass, &t);
    let (eps, alpha) = (1e-2, 1e-3);
    for seed in 0..3 {
        let mut d = sample_weighted_distances(&emb, &mass, dkw_pairs(eps, alpha), seed).unwrap();
        let err = sup(&ecdf(&mut d, &t), &exact);
        assert!(err <= eps, "seed {seed}: sup |F_n - F_w| = {err} > {eps}");
        let mut u = sample_distances(&emb, dkw_pairs(eps, alpha), seed);
        let off = sup(&ecdf(&mut u, &t), &exact);
        assert!(off > 3.0 * eps, "uniform draws fit the weighted CDF: {off}");
    }
    // Equal masses draw from the uniform distribution over pairs.
    let mut d = sample_weighted_distances(&emb, &vec![2.5; emb.n], 40_000, 7).unwrap();
    let mut all = all_distances(&emb);
    let err = sup(&ecdf(&mut d, &t), &ecdf(&mut all, &t));
    assert!(err <= eps, "equal masses: {err}");
}

/// Through the parameters: area weights need the masses and sampled pairs; the histogram's
/// counts are those of the weighted draws, deterministic per seed.
#[test]
fn area_weights_through_the_parameters() {
    let emb = random_embedding(200, 4, 3);
    let mass = lopsided_masses(&emb);
    let sampled = HistogramParams {
        pairs: PairMode::Sampled {
            eps: 2e-2,
            alpha: 1e-3,
            seed: 4,
            range: Default::default(),
        },
        weights: PairWeights::Area,
        ..Default::default()
    };
    let h = histogram_with_mass(&emb, &mass, &sampled).unwrap();
    assert_eq!(h.stats.n_pairs, dkw_pairs(2e-2, 1e-3));
    assert_eq!(h.counts.iter().sum::<u64>(), h.stats.n_pairs);
    assert_eq!(h, histogram_with_mass(&emb, &mass, &sampled).unwrap());
    let vertex = HistogramParams {
        weights: PairWeights::Vertex,
        ..sampled.clone()
    };
    assert_ne!(h.counts, histogram(&emb, &vertex).unwrap().counts);
    let bad = |mass: &[f64], p: &HistogramParams| match histogram_with_mass(&emb, mass, p) {
        Err(HistogramError::BadParameter(m)) => m,
        other => panic!("accepted: {other:?}"),
    };
    // Exact pairs take area weights too: every pair once, counts in units of weight.
    let exact_area = HistogramParams {
        pairs: PairMode::Exact,
        ..sampled.clone()
    };
    let e = histogram_with_mass(&emb, &mass, &exact_area).unwrap();
    assert_eq!(e.stats.n_pairs, 200 * 199 / 2);
    assert_ne!(e.counts.iter().sum::<u64>(), e.stats.n_pairs);
    assert!(bad(&mass[1..], &exact_area).contains("199 masses for 200"));
    assert!(matches!(
        histogram(&emb, &sampled),
        Err(HistogramError::BadParameter(_))
    ));
    assert!(bad(&mass[1..], &sampled).contains("199 masses for 200"));
    let mut m = mass.clone();
    m[7] = f64::NAN;
    assert!(bad(&m, &sampled).contains("vertex 7"));
    m[7] = -1.0;
    assert!(bad(&m, &sampled).contains("vertex 7"));
    let mut one = vec![0.0; emb.n];
    one[3] = 1.0;
    for p in [&sampled, &exact_area] {
        assert!(bad(&one, p).contains("fewer than two"));
        assert!(bad(&vec![0.0; emb.n], p).contains("fewer than two"));
    }
    one[4] = 1e-3;
    assert!(bad(&one, &sampled).contains("nearly all"));
    let two = histogram_with_mass(&emb, &one, &exact_area).unwrap();
    let (d34, bin) = (
        all_distances(&Embedding {
            n: 2,
            dim: emb.dim,
            data: [emb.row(3), emb.row(4)].concat().into(),
            weights: emb.weights.clone(),
        })[0],
        Binning::new(two.stats.min, two.stats.max, two.bins()),
    );
    // One pair weighs anything: all of the distribution is in its bin.
    let cdf = two.cdf();
    let i = bin.index(d34);
    assert!(cdf[..i].iter().all(|&f| f == 0.0) && cdf[i..].iter().all(|&f| f == 1.0));
    // Bin counts the kernels' truncation to `i32` cannot hold are refused, as is none.
    for bins in [0, MAX_BINS + 1, usize::MAX] {
        let p = HistogramParams {
            bins,
            pairs: PairMode::Exact,
            weights: PairWeights::Vertex,
            ..Default::default()
        };
        assert!(bad(&mass, &p).contains("bins must be in"), "{bins}");
    }
}

/// The area-weighted CDF and moments of all pairs, directly: pair `(p, q)` weighs
/// `m_p m_q`, binned on the bracket of all pairs.
fn direct_weighted(emb: &Embedding, mass: &[f64], bins: usize) -> (Vec<f64>, f64, f64) {
    let d = all_distances(emb);
    let w: Vec<f64> = (0..emb.n)
        .flat_map(|p| (p + 1..emb.n).map(move |q| mass[p] * mass[q]))
        .collect();
    let (min, max) = d
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let bin = Binning::new(min, max, bins);
    let mut at = vec![0.0; bins + 1];
    for (&v, &w) in d.iter().zip(&w) {
        at[bin.index(v)] += w;
    }
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    let cdf = at
        .iter()
        .map(|a| {
            acc += a;
            acc / total
        })
        .collect();
    let mean = d.iter().zip(&w).map(|(v, w)| v * w).sum::<f64>() / total;
    let var = d
        .iter()
        .zip(&w)
        .map(|(v, w)| w * (v - mean) * (v - mean))
        .sum::<f64>()
        / total;
    (cdf, mean, var.sqrt())
}

/// Exact area weights: the CDF and moments of the pairs weighed one by one, in every build
/// (the same counts from each: the bracket is certified), on one thread and on three; with
/// equal masses, the vertex-weighted CDF.
#[test]
fn exact_area_weights_agree_with_the_direct_pairs() {
    // Small clouds: CI runs this under emulated processors too.
    let cases = [
        (random_embedding(157, 7, 3), 512, 99),
        (random_embedding(600, 30, 6), 100, 99),
        (near_duplicates(302, 20, 5), 64, 99),
        (lattice(300), 32, 298),
        (falling(300, 99, 12), 64, 99),
    ];
    let kernels = runnable_kernels();
    for (emb, tile, bins) in cases {
        let mass = lopsided_masses(&emb);
        let (want, mean, std) = direct_weighted(&emb, &mass, bins);
        let params = |kernel| HistogramParams {
            tile,
            bins,
            kernel,
            weights: PairWeights::Area,
            ..Default::default()
        };
        let h = histogram_with_mass(&emb, &mass, &params(KernelChoice::Portable)).unwrap();
        let err = sup(&h.cdf(), &want);
        assert!(err < 1e-12, "n = {}: sup |F - F_direct| = {err}", emb.n);
        assert!(
            (h.stats.mean - mean).abs() <= 1e-12 * mean,
            "{} {mean}",
            h.stats.mean
        );
        assert!(
            (h.stats.std - std).abs() <= 1e-9 * std,
            "{} {std}",
            h.stats.std
        );
        assert_eq!(h.stats.n_pairs, (emb.n * (emb.n - 1) / 2) as u64);
        for &k in &kernels {
            let choice = match k {
                Kernel::Portable => KernelChoice::Portable,
                Kernel::Avx2 => KernelChoice::Avx2,
                Kernel::Avx512 => KernelChoice::Avx512,
                Kernel::Amx => KernelChoice::Amx,
            };
            let other = histogram_with_mass(&emb, &mass, &params(choice)).unwrap();
            // As for vertex weights: the same counts, extremes from the Gram form in f64 or
            // directly, equal to 1e-12 of the largest.
            assert_eq!(other.counts, h.counts, "{k:?}");
            let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * h.stats.max;
            assert!(near(other.stats.min, h.stats.min) && near(other.stats.max, h.stats.max));
        }
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let again = pool
                .install(|| histogram_with_mass(&emb, &mass, &params(KernelChoice::Portable)))
                .unwrap();
            assert_eq!(again, h, "{threads} threads");
        }
        // Equal masses: the vertex-weighted distribution (both moments in f64).
        let portable = params(KernelChoice::Portable);
        let even = histogram_with_mass(&emb, &vec![0.7; emb.n], &portable);
        let vertex = histogram(
            &emb,
            &HistogramParams {
                weights: PairWeights::Vertex,
                ..portable
            },
        );
        let (even, vertex) = (even.unwrap(), vertex.unwrap());
        assert!(sup(&even.cdf(), &vertex.cdf()) < 1e-12);
        assert!((even.stats.mean - vertex.stats.mean).abs() <= 1e-12 * vertex.stats.mean);
    }
}

/// Sampled area weights are within their DKW bound of the exact area-weighted CDF, at every
/// edge of the exact histogram, for several seeds: the two modes agree as stated.
#[test]
fn sampled_area_weights_are_within_the_dkw_bound_of_the_exact_ones() {
    let emb = random_embedding(1500, 6, 13);
    let mass = lopsided_masses(&emb);
    let exact = HistogramParams {
        weights: PairWeights::Area,
        ..Default::default()
    };
    let h = histogram_with_mass(&emb, &mass, &exact).unwrap();
    let delta = (h.stats.max - h.stats.min) / h.bins() as f64;
    let edges: Vec<f64> = (0..=h.bins())
        .map(|i| h.stats.min + i as f64 * delta)
        .collect();
    let (eps, alpha) = (5e-3, 1e-3);
    for seed in 0..3 {
        let mut d = sample_weighted_distances(&emb, &mass, dkw_pairs(eps, alpha), seed).unwrap();
        // The last edge is the farthest pair itself: every draw is at or below it.
        let err = sup(&ecdf(&mut d, &edges[..h.bins()]), &h.cdf()[..h.bins()]);
        assert!(
            err <= eps,
            "seed {seed}: sup |F_n - F_exact| = {err} > {eps}"
        );
    }
}

/// The sampled bins span the probes' extremes where the sample falls short of them, and the
/// sample's alone with `range = "sample"`; the probes' farthest pair is the exact one here.
#[test]
fn sampled_ranges_are_widened_by_the_probes() {
    let emb = random_embedding(2000, 6, 8);
    let exact = histogram(&emb, &HistogramParams::default()).unwrap();
    let sampled = |range| {
        let p = HistogramParams {
            pairs: PairMode::Sampled {
                eps: 5e-2,
                alpha: 1e-2,
                seed: 3,
                range,
            },
            ..Default::default()
        };
        histogram(&emb, &p).unwrap()
    };
    let (probes, sample) = (sampled(SampleRange::Probes), sampled(SampleRange::Sample));
    // About a thousand draws among two million pairs miss the farthest and the closest.
    assert!(sample.stats.max < exact.stats.max, "{:?}", sample.stats);
    assert!(sample.stats.min > exact.stats.min, "{:?}", sample.stats);
    assert!((probes.stats.max - exact.stats.max).abs() <= 1e-12 * exact.stats.max);
    assert!(probes.stats.min <= sample.stats.min && probes.stats.min >= exact.stats.min);
    assert_eq!(probes.stats.n_pairs, sample.stats.n_pairs);
    // The same draws; the moments differ only by the fixed point's scale (`1 / max`).
    assert!((probes.stats.mean - sample.stats.mean).abs() <= 1e-9 * sample.stats.mean);
    assert_ne!(probes.counts, sample.counts);
}

/// The certified passes' bound on a root's error away from zero: for `a >= 2 e` and any
/// `b >= 0` within `e` of `a`, `|sqrt a - sqrt b| <= ROOT_ERROR e / sqrt a`, down to the worst
/// case `b = a - e` at `a = 2 e`, where it is nearly tight.
#[cfg(target_arch = "x86_64")]
#[test]
fn the_root_error_bound_holds_away_from_zero() {
    let bound = f64::from(super::certified::ROOT_ERROR);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst = 0.0f64;
    for i in 0..200_000 {
        let e: f64 = 10f64.powf(rng.gen_range(-12.0..0.0));
        let a = if i % 2 == 0 {
            2.0 * e
        } else {
            e * rng.gen_range(2.0..1e6)
        };
        let b = (a + e * rng.gen_range(-1.0..=1.0f64)).max(0.0);
        let ratio = (a.sqrt() - b.sqrt()).abs() * a.sqrt() / e;
        worst = worst.max(ratio);
        assert!(ratio <= bound, "a {a} b {b} e {e}: {ratio}");
    }
    // The worst case, b = a - e at a = 2 e: 1 / (1 + sqrt(1/2)).
    let tight = (2f64.sqrt() - 1.0) * 2f64.sqrt();
    assert!(tight <= bound && bound < tight * 1.002, "{tight} {bound}");
    assert!(worst > 0.5, "{worst}");
}

/// Where the embedding's scale leaves the range the single-precision bound holds in (squared
/// norms above `1e20` or below `1e-20`), the certified builds run their plain `f64` passes (on
/// AVX-512 the fused one): the counts are those of the unscaled cloud on every build, since a
/// power-of-two scale changes no rounding, and the extremes scale exactly.
#[test]
fn out_of_range_scales_take_the_plain_passes() {
    let base = random_embedding(700, 9, 5);
    let params = HistogramParams {
        tile: 64,
        ..Default::default()
    };
    let (reference, _) = exact(&base, &params, true, Kernel::Portable).unwrap();
    let kernels = runnable_kernels();
    for e in [40, -40] {
        let s = 2f64.powi(e);
        let mut emb = base.clone();
        emb.data = base.data.iter().map(|v| v * s).collect::<Vec<_>>().into();
        let top = (0..emb.n)
            .map(|p| emb.row(p).iter().map(|v| v * v).sum::<f64>())
            .fold(0.0f64, f64::max);
        assert!(!(1e-20..=1e20).contains(&top), "{top}");
        for &kernel in &kernels {
            for one_pass in [true, false] {
                let (h, _) = exact(&emb, &params, one_pass, kernel).unwrap();
                let what = format!("{kernel:?} scale 2^{e} one_pass {one_pass}");
                assert_eq!(h.kernel, Some(kernel), "{what}");
                assert_eq!(h.counts, reference.counts, "{what}");
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b;
                assert!(close(h.stats.min, reference.stats.min * s), "{what}");
                assert!(close(h.stats.max, reference.stats.max * s), "{what}");
            }
        }
    }
}
