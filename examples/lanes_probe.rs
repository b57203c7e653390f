use std::time::Instant;
use wdd::curve::{lanes, DistanceKind, GroundMetric, distance_within};
fn main() {
    let m = 100; let n = 4000;
    let mut s = 1u64;
    let mut rnd = move || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 11) as f64 / (1u64 << 53) as f64 };
    let cs: Vec<(Vec<f64>, Vec<f64>)> = (0..n).map(|_| { let p = 0.5 + 2.0*rnd(); ((0..m).map(|i| i as f64 / 99.0).collect(), (0..m).map(|i| (i as f64/99.0).powf(p)).collect()) }).collect();
    let cols: Vec<(&[f64], &[f64])> = cs.iter().map(|(x,f)| (&x[..], &f[..])).collect();
    let g = GroundMetric::default();
    let t = Instant::now();
    let mut acc = 0.0;
    for b in &cols[1..] { acc += distance_within(cols[0], *b, DistanceKind::Frechet, g, f64::INFINITY).unwrap(); }
    let sc = t.elapsed().as_secs_f64() / (n-1) as f64 * 1e6;
    println!("scalar {sc:.2} us/pair {acc}");
    for b in lanes::Build::ALL { if !b.available() {continue;}
        let t = Instant::now();
        let mut acc2 = 0.0;
        for _ in 0..3 { for d in lanes::frechet_many_with(b, cols[0], &cols[1..], g, f64::INFINITY) { acc2 += d.unwrap(); } }
        let us = t.elapsed().as_secs_f64() / (3*(n-1)) as f64 * 1e6;
        println!("{} {us:.2} us/pair {}", b.name(), acc2/3.0);
    }
}
