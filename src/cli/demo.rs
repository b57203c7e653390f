//! `wdd demo`: a built-in labelled collection of synthetic shapes (isometric bends, remeshings
//! and jitter of four base surfaces) written to disk and ingested through the cached pipeline,
//! then the distance table of the default collection descriptor and the retrieval scores, with
//! no input data at all. `wdd demo --hard` writes instead the four hard collections the
//! selection protocol of `wdd bench-retrieval` is run on (near proportions; different objects
//! of one kind, as tubes and as solids, the solids once evenly and once unevenly meshed).

use super::StageArgs;
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::curve::Curve;
use wdd::mesh::implicit::V;
use wdd::mesh::{synth, write, Mesh};
use wdd::pipeline::{self, IngestOptions};
use wdd::retrieval;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the generated meshes and their curves.
    #[arg(long, short, default_value = "wdd-demo")]
    pub out: PathBuf,
    /// Writes the four hard collections instead (`OUT/hard/proportions`, `OUT/hard/kinds`,
    /// `OUT/hard/objects`, `OUT/hard/uneven`, each with classes.csv) for
    /// `wdd bench-retrieval`, and computes nothing.
    #[arg(long)]
    pub hard: bool,
    #[command(flatten)]
    pub store: super::ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

/// A seeded stream of uniform numbers in `[lo, hi)`.
struct Draw(rand_chacha::ChaCha8Rng);

impl Draw {
    fn new(seed: u64) -> Draw {
        use rand::SeedableRng;
        Draw(rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }
    fn in_(&mut self, lo: f64, hi: f64) -> f64 {
        use rand::Rng;
        self.0.gen_range(lo..hi)
    }
    fn pick<T: Copy>(&mut self, from: &[T]) -> T {
        use rand::Rng;
        from[self.0.gen_range(0..from.len())]
    }
}

/// A mesh as a scan would give it: remeshed at one of a few resolutions (already in `mesh`),
/// vertex noise relative to its size, on three meshes in ten one to three holes (each 2-4 % of
/// the bounding-box diagonal across), then a random rotation and scale. The holes have a
/// random stream of their own, so every other draw is that of the collections without them.
fn as_scanned(mesh: &Mesh, size: f64, d: &mut Draw, seed: u64) -> Mesh {
    use rand::{Rng, SeedableRng};
    let mut h = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x686f_6c65);
    let mesh = if h.gen::<f64>() < 0.3 {
        let (holes, radius) = (h.gen_range(1..=3), h.gen_range(0.01..0.02));
        synth::punch_holes(mesh, holes, radius, h.gen())
    } else {
        mesh.clone()
    };
    let noisy = synth::jitter(&mesh, d.in_(0.002, 0.01) * size, seed);
    let axis = [d.in_(-1.0, 1.0), d.in_(-1.0, 1.0), d.in_(0.1, 1.0)];
    // Any angle; the bound is 6.28 rather than TAU because the collections of
    // docs/retrieval.md were drawn with it (changing it changes every mesh).
    #[allow(clippy::approx_constant)]
    synth::transform(
        &noisy,
        synth::rotation(axis, d.in_(0.0, 6.28)),
        d.in_(0.5, 2.0),
        [0.0; 3],
    )
}

/// Hard collection 1, *proportions*: five classes of one articulated limb whose proportions
/// differ by 8-15 % (thickness, joint placement, length, a third joint), eight poses each at
/// three resolutions, with noise, rotation and scale. Near classes, as in figures that share a
/// skeleton.
pub fn proportions() -> Vec<(String, String, Mesh)> {
    let classes: [(&str, f64, f64, &[f64]); 5] = [
        ("base", 6.0, 0.40, &[2.0, 4.0]),
        ("thick", 6.0, 0.45, &[2.0, 4.0]),
        ("inner_joints", 6.0, 0.40, &[2.5, 3.5]),
        ("long", 6.8, 0.40, &[2.27, 4.53]),
        ("three_joints", 6.0, 0.40, &[1.5, 3.0, 4.5]),
    ];
    let mut d = Draw::new(17);
    let mut out = Vec::new();
    for (c, (name, length, radius, joints)) in classes.iter().enumerate() {
        for pose in 0..8 {
            let angles: Vec<f64> = joints.iter().map(|_| d.in_(-1.3, 1.3)).collect();
            let (nu, nv) = d.pick(&[(60, 14), (80, 18), (100, 22)]);
            let m = synth::limb(*length, *radius, joints, &angles, 0.7, nu, nv);
            let seed = (c * 100 + pose) as u64;
            out.push((
                name.to_string(),
                format!("{name}_{pose}"),
                as_scanned(&m, *radius, &mut d, seed),
            ));
        }
    }
    out
}

/// Hard collection 2, *kinds*: four classes of different objects of one kind each (rings of
/// any thickness, two-jointed fingers of any slenderness, rolled sheets of any aspect, snakes
/// of four to six joints), six objects a class, each at its own resolution, noise, rotation and
/// scale: what class-level benchmarks are made of.
pub fn kinds() -> Vec<(String, String, Mesh)> {
    let mut d = Draw::new(29);
    let mut out = Vec::new();
    for i in 0..6 {
        let seed = 1000 + i as u64;
        let r = d.in_(0.3, 0.9);
        let res = d.pick(&[(48, 16), (64, 20), (80, 24)]);
        let ring = synth::torus(2.0, r, res.0, res.1);
        out.push((
            "ring".into(),
            format!("ring_{i}"),
            as_scanned(&ring, r, &mut d, seed),
        ));
        let radius = 5.0 / d.in_(10.0, 16.0);
        let angles = [d.in_(-1.2, 1.2), d.in_(-1.2, 1.2)];
        let finger = synth::limb(5.0, radius, &[1.7, 3.4], &angles, 0.6, res.0, res.1 - 4);
        out.push((
            "finger".into(),
            format!("finger_{i}"),
            as_scanned(&finger, radius, &mut d, seed + 1),
        ));
        let width = 4.0 / d.in_(2.0, 5.0);
        let sheet = synth::bend_x(
            &synth::strip(
                4.0,
                width,
                res.0,
                (res.0 as f64 * width / 4.0).ceil() as usize + 2,
            ),
            d.in_(0.0, 4.5),
        );
        out.push((
            "sheet".into(),
            format!("sheet_{i}"),
            as_scanned(&sheet, width, &mut d, seed + 2),
        ));
        let n_joints = 4 + i % 3;
        let joints: Vec<f64> = (1..=n_joints)
            .map(|j| 10.0 * j as f64 / (n_joints + 1) as f64)
            .collect();
        let angles: Vec<f64> = joints.iter().map(|_| d.in_(-1.0, 1.0)).collect();
        let radius = 10.0 / d.in_(25.0, 40.0);
        let snake = synth::limb(10.0, radius, &joints, &angles, 0.8, 2 * res.0, 12);
        out.push((
            "snake".into(),
            format!("snake_{i}"),
            as_scanned(&snake, radius, &mut d, seed + 3),
        ));
    }
    out
}

/// Hard collection 3, *objects*: six classes of different objects of one kind each, built as
/// solids and meshed (`wdd::mesh::implicit`): four-legged animals (body, leg, neck, head and
/// tail proportions all drawn), two-legged figures (proportions and arm pose), chairs (legs,
/// solid or open backs, arms or none), tables (round or rectangular tops, four legs or a
/// pedestal), cups (tapers, wall thickness, a handle or none) and bottles (body, shoulder and
/// neck), seven of each at one of three grid resolutions, then noise, rotation and scale as
/// scans are: the structure of class-level benchmarks, with near kinds (cups and bottles,
/// chairs and tables, animals and figures).
pub fn objects() -> Vec<(String, String, Mesh)> {
    objects_drawn(43, 3000, false)
}

/// Hard collection 4, *uneven*: other objects of the same six kinds (a draw of their own), each
/// meshed more coarsely and then refined on one side of a random plane through it
/// ([`synth::refine_side`]: four times the vertices per area there), then scanned as the
/// others. Meshes of one shape from different sources are sampled unevenly, and a descriptor
/// that counts vertex pairs sees the sampling as well as the shape; this collection makes that
/// visible to the protocol.
pub fn uneven() -> Vec<(String, String, Mesh)> {
    objects_drawn(47, 5000, true)
}

/// The objects of [`objects`] drawn from the stream `draw`, with mesh seeds from `base`; with
/// `uneven`, each meshed at a coarser grid and refined on one side of a random plane.
fn objects_drawn(draw: u64, base: u64, uneven: bool) -> Vec<(String, String, Mesh)> {
    use wdd::mesh::implicit::{
        capsule, cylinder_z, round_box, smooth_difference, smooth_union, torus_y,
    };
    let mut d = Draw::new(draw);
    let mut out = Vec::new();
    let u = |a: f64, b: f64, k: f64| smooth_union(a, b, k);
    for i in 0..7 {
        let seed = base + 10 * i as u64;
        // Grid cells across the object's largest side.
        let res = if uneven {
            d.pick(&[32.0, 40.0, 48.0])
        } else {
            d.pick(&[48.0, 60.0, 72.0])
        };
        let mut push = |class: &str, m: Mesh, size: f64, d: &mut Draw, s: u64| {
            let m = if uneven {
                // The plane has a stream of its own, as the holes do.
                let mut p = Draw::new(s ^ 0x756e_6576);
                let dir = [p.in_(-1.0, 1.0), p.in_(-1.0, 1.0), p.in_(-1.0, 1.0)];
                let l = dir.iter().map(|c| c * c).sum::<f64>().sqrt().max(1e-9);
                synth::refine_side(&m, dir.map(|c| c / l), p.in_(-0.3, 0.3))
            } else {
                m
            };
            out.push((
                class.into(),
                format!("{class}_{i}"),
                as_scanned(&m, size, d, s),
            ));
        };

        // A four-legged animal: a body, four legs, a neck and head in front, a tail.
        let (bl, br) = (d.in_(1.6, 2.8), d.in_(0.25, 0.5));
        let (ll, lr) = (d.in_(0.7, 1.6), d.in_(0.08, 0.18));
        let (nl, na, hl, hr) = (
            d.in_(0.4, 1.2),
            d.in_(0.3, 1.2),
            d.in_(0.3, 0.7),
            d.in_(0.15, 0.3),
        );
        let (tl, ta) = (d.in_(0.2, 1.4), d.in_(-0.6, 0.8));
        let splay = d.in_(-0.25, 0.25);
        let h = ll;
        let front = [bl / 2.0, 0.0, h];
        let neck_end = [front[0] + nl * na.cos(), 0.0, h + nl * na.sin()];
        let head_end = [neck_end[0] + hl, 0.0, neck_end[2] - 0.2 * hl];
        let tail_end = [-bl / 2.0 - tl * ta.cos(), 0.0, h + tl * ta.sin()];
        let animal = |p: V| {
            let mut s = capsule(p, [-bl / 2.0, 0.0, h], front, br, 0.9 * br);
            for (x, y) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                let top = [x * (bl / 2.0 - 0.5 * br), y * 0.5 * br, h];
                let foot = [top[0] + x * splay * ll, y * (0.5 * br + 0.1 * ll), 0.0];
                s = u(s, capsule(p, top, foot, lr, 0.8 * lr), 0.08);
            }
            s = u(s, capsule(p, front, neck_end, 0.6 * br, 0.5 * hr), 0.1);
            s = u(s, capsule(p, neck_end, head_end, hr, 0.6 * hr), 0.08);
            u(
                s,
                capsule(p, [-bl / 2.0, 0.0, h], tail_end, 0.3 * br, 0.1 * br),
                0.06,
            )
        };
        let reach = bl / 2.0 + (nl + hl).max(tl) + br;
        let box_ = ([-reach, -reach, -0.2], [reach, reach, h + nl + hl + br]);
        push(
            "animal",
            solid(&animal, box_, res, 0.8 * lr),
            bl,
            &mut d,
            seed,
        );

        // A two-legged figure: legs, a torso, two arms in a drawn pose, a head.
        let (leg, torso, tr) = (d.in_(0.8, 1.2), d.in_(0.6, 1.0), d.in_(0.12, 0.25));
        let (arm, ar, lr) = (d.in_(0.5, 0.9), d.in_(0.04, 0.08), d.in_(0.05, 0.1));
        let (lift, stance, head) = (d.in_(-1.3, 1.3), d.in_(0.05, 0.35), d.in_(0.1, 0.18));
        let hip = leg;
        let shoulder = hip + torso;
        let figure = |p: V| {
            let mut s = capsule(p, [0.0, 0.0, hip], [0.0, 0.0, shoulder], tr, 0.9 * tr);
            for y in [1.0, -1.0] {
                let foot = [0.0, y * (0.5 * tr + stance * leg), 0.0];
                s = u(
                    s,
                    capsule(p, [0.0, y * 0.5 * tr, hip], foot, lr, 0.7 * lr),
                    0.05,
                );
                let root = [0.0, y * tr, shoulder - 0.1];
                // `lift` from the horizontal: below 0 the arm hangs, above it rises.
                let hand = [
                    root[0] + 0.15 * arm,
                    root[1] + y * arm * lift.cos(),
                    root[2] + arm * lift.sin(),
                ];
                s = u(s, capsule(p, root, hand, ar, 0.8 * ar), 0.04);
            }
            u(
                s,
                capsule(
                    p,
                    [0.0, 0.0, shoulder + head],
                    [0.0, 0.0, shoulder + 1.5 * head],
                    head,
                    head,
                ),
                0.05,
            )
        };
        let reach = tr + arm + stance * leg + 0.2;
        let box_ = (
            [-reach, -reach, -0.1],
            [reach, reach, shoulder + 2.0 * head + 0.3],
        );
        push(
            "figure",
            solid(&figure, box_, res, 0.8 * ar.min(lr)),
            shoulder,
            &mut d,
            seed + 1,
        );

        // A chair: a seat, four legs, a solid or open back, arms or none.
        let (sw, sd, st) = (d.in_(0.4, 0.6), d.in_(0.4, 0.6), d.in_(0.04, 0.08));
        let (sh, bh, lw) = (d.in_(0.8, 1.1), d.in_(0.6, 1.1), d.in_(0.04, 0.07));
        let (open_back, arms) = (d.in_(0.0, 1.0) < 0.5, d.in_(0.0, 1.0) < 0.4);
        let chair = |p: V| {
            let mut s = round_box(p, [0.0, 0.0, sh], [sw, sd, st], 0.02);
            for (x, y) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                let c = [x * (sw - lw), y * (sd - lw), sh / 2.0];
                s = s.min(round_box(p, c, [lw, lw, sh / 2.0], 0.01));
            }
            let back_y = -sd + st;
            if open_back {
                for x in [1.0, -1.0] {
                    let c = [x * (sw - lw), back_y, sh + bh / 2.0];
                    s = s.min(round_box(p, c, [lw, lw, bh / 2.0], 0.01));
                }
                s = s.min(round_box(
                    p,
                    [0.0, back_y, sh + bh - 0.1],
                    [sw, lw, 0.1],
                    0.02,
                ));
            } else {
                s = s.min(round_box(
                    p,
                    [0.0, back_y, sh + bh / 2.0],
                    [sw, st, bh / 2.0],
                    0.02,
                ));
            }
            if arms {
                for x in [1.0, -1.0] {
                    s = s.min(round_box(
                        p,
                        [x * (sw - lw), 0.0, sh + 0.25],
                        [lw, sd, lw],
                        0.01,
                    ));
                    s = s.min(round_box(
                        p,
                        [x * (sw - lw), sd - lw, sh + 0.12],
                        [lw, lw, 0.12],
                        0.01,
                    ));
                }
            }
            s
        };
        let box_ = ([-sw, -sd, 0.0], [sw, sd, sh + bh]);
        push(
            "chair",
            solid(&chair, box_, res, lw.min(st)),
            sh + bh,
            &mut d,
            seed + 2,
        );

        // A table: a rectangular or round top on four legs or on a pedestal.
        let (tw, tdp, th, tt) = (
            d.in_(0.6, 1.5),
            d.in_(0.5, 1.0),
            d.in_(0.4, 1.0),
            d.in_(0.03, 0.07),
        );
        let (round, pedestal) = (d.in_(0.0, 1.0) < 0.5, d.in_(0.0, 1.0) < 0.4);
        let lw = d.in_(0.04, 0.08);
        let table = |p: V| {
            let mut s = if round {
                cylinder_z(p, [0.0, 0.0, th], tdp, tt)
            } else {
                round_box(p, [0.0, 0.0, th], [tw, tdp, tt], 0.02)
            };
            if pedestal {
                s = u(
                    s,
                    cylinder_z(p, [0.0, 0.0, th / 2.0], 2.0 * lw, th / 2.0),
                    0.05,
                );
                s = u(s, cylinder_z(p, [0.0, 0.0, 0.03], 0.35 * tdp, 0.03), 0.05);
            } else {
                let (ax, ay) = if round {
                    (0.6 * tdp, 0.6 * tdp)
                } else {
                    (tw - 2.0 * lw, tdp - 2.0 * lw)
                };
                for (x, y) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    s = s.min(round_box(
                        p,
                        [x * ax, y * ay, th / 2.0],
                        [lw, lw, th / 2.0],
                        0.01,
                    ));
                }
            }
            s
        };
        let w = if round { tdp } else { tw };
        let box_ = ([-w, -w, 0.0], [w, w, th + tt]);
        push(
            "table",
            solid(&table, box_, res, lw.min(tt)),
            2.0 * w,
            &mut d,
            seed + 3,
        );

        // A cup: an open tapered shell, a handle or none.
        let (r0, r1, ch, wall) = (
            d.in_(0.25, 0.45),
            d.in_(0.3, 0.6),
            d.in_(0.5, 1.1),
            d.in_(0.05, 0.1),
        );
        let handle = d.in_(0.0, 1.0) < 0.6;
        let cone = move |p: V, shrink: f64, z0: f64, z1: f64| {
            let t = ((p[2] - z0) / (z1 - z0)).clamp(0.0, 1.0);
            let r = r0 + t * (r1 - r0) - shrink;
            let side = (p[0].hypot(p[1]) - r) / (1.0 + ((r1 - r0) / ch).powi(2)).sqrt();
            side.max(z0 - p[2]).max(p[2] - z1)
        };
        let cup = |p: V| {
            let shell =
                smooth_difference(cone(p, 0.0, 0.0, ch), cone(p, wall, wall, ch + 1.0), 0.01);
            if handle {
                let rm = 0.5 * (r0 + r1);
                let h = torus_y(p, [rm, 0.0, ch / 2.0], 0.25 * ch, 0.6 * wall);
                let s = u(shell, h, 0.03);
                s.max(-cone(p, wall, wall, ch + 1.0))
            } else {
                shell
            }
        };
        let reach = r1.max(0.5 * (r0 + r1) + 0.25 * ch + wall) + 0.05;
        let box_ = ([-r1, -r1, 0.0], [reach, r1, ch]);
        push(
            "cup",
            solid(&cup, box_, res, wall),
            ch.max(2.0 * r1),
            &mut d,
            seed + 4,
        );

        // A bottle: a closed solid of revolution, body, shoulder and neck.
        let (rb, hb, rn, hn) = (
            d.in_(0.2, 0.45),
            d.in_(0.5, 1.2),
            d.in_(0.06, 0.14),
            d.in_(0.2, 0.6),
        );
        let shoulder = d.in_(0.05, 0.25);
        let bottle = |p: V| {
            let body = cylinder_z(p, [0.0, 0.0, hb / 2.0], rb, hb / 2.0);
            let neck = cylinder_z(p, [0.0, 0.0, hb + hn / 2.0], rn, hn / 2.0 + 0.05);
            let s = u(body, neck, shoulder);
            u(
                s,
                capsule(
                    p,
                    [0.0, 0.0, hb + hn],
                    [0.0, 0.0, hb + hn],
                    1.3 * rn,
                    1.3 * rn,
                ),
                0.02,
            )
        };
        let box_ = ([-rb, -rb, 0.0], [rb, rb, hb + hn + 0.2]);
        push(
            "bottle",
            solid(&bottle, box_, res, rn),
            hb + hn,
            &mut d,
            seed + 5,
        );
    }
    out
}

/// A solid's surface in `box_` (grown by a tenth): `res` grid cells across its largest side,
/// or more where its thinnest part (radius `thin`) needs them, 2.5 cells across that radius
/// (up to 140 across the largest side). The generators are tested to give one closed piece (a
/// non-manifold edge where surface nets joins two sheets at an ambiguous cell is rare and
/// allowed).
fn solid(sdf: &(dyn Fn(V) -> f64 + Sync), box_: ([f64; 3], [f64; 3]), res: f64, thin: f64) -> Mesh {
    let (lo, hi) = box_;
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let grow = 0.1 * size;
    let lo = lo.map(|c| c - grow);
    let hi = hi.map(|c| c + grow);
    let cell = (size / res).min(thin / 2.5).max(size / 140.0);
    let (mesh, share) =
        wdd::mesh::implicit::mesh(sdf, lo, hi, cell).expect("every generated solid has a surface");
    assert!(
        share > 0.999,
        "a generated solid fell apart ({share} of it kept)"
    );
    mesh
}

/// Writes a collection and its classes.csv into `dir`.
fn write_collection(dir: &std::path::Path, shapes: &[(String, String, Mesh)]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut classes = String::from("path,class\n");
    for (class, name, mesh) in shapes {
        let path = dir.join(format!("{name}.off"));
        write::save(mesh, &path).with_context(|| format!("writing {}", path.display()))?;
        classes.push_str(&format!("{name}.off,{class}\n"));
    }
    std::fs::write(dir.join("classes.csv"), classes)?;
    Ok(())
}

/// The demo collection: (class, name, mesh). Five classes of five shapes: four poses of an
/// articulated limb (or isometric rolls / jitter for the strip and the torus) and a remeshed
/// copy at a finer resolution.
pub fn collection() -> Vec<(&'static str, String, Mesh)> {
    let mut out = Vec::new();
    let poses2 = [[0.0, 0.0], [0.8, 0.5], [1.4, -1.0], [-0.6, 1.3]];
    for (i, a) in poses2.iter().enumerate() {
        out.push((
            "finger",
            format!("finger_pose{i}"),
            synth::limb(5.0, 0.35, &[1.7, 3.4], a, 0.6, 60, 16),
        ));
    }
    out.push((
        "finger",
        "finger_fine".into(),
        synth::limb(5.0, 0.35, &[1.7, 3.4], &[1.0, 0.7], 0.6, 84, 22),
    ));
    for (i, a) in [0.0, 0.7, 1.3, -1.1].iter().enumerate() {
        out.push((
            "arm",
            format!("arm_pose{i}"),
            synth::limb(4.0, 0.7, &[2.0], &[*a], 1.2, 40, 20),
        ));
    }
    out.push((
        "arm",
        "arm_fine".into(),
        synth::limb(4.0, 0.7, &[2.0], &[0.9], 1.2, 56, 28),
    ));
    let poses4 = [
        [0.0; 4],
        [0.6, -0.6, 0.6, -0.6],
        [1.0, 1.0, -0.5, 0.3],
        [-0.8, 0.2, 1.2, 0.9],
    ];
    for (i, a) in poses4.iter().enumerate() {
        out.push((
            "snake",
            format!("snake_pose{i}"),
            synth::limb(10.0, 0.3, &[2.0, 4.0, 6.0, 8.0], a, 0.8, 100, 12),
        ));
    }
    out.push((
        "snake",
        "snake_fine".into(),
        synth::limb(10.0, 0.3, &[2.0, 4.0, 6.0, 8.0], &[0.5; 4], 0.8, 140, 16),
    ));
    for (i, bend) in [0.0, 1.5, 3.0, 4.5].into_iter().enumerate() {
        out.push((
            "strip",
            format!("strip_roll{i}"),
            synth::bend_x(&synth::strip(4.0, 1.0, 60, 15), bend),
        ));
    }
    out.push((
        "strip",
        "strip_fine".into(),
        synth::bend_x(&synth::strip(4.0, 1.0, 84, 21), 2.0),
    ));
    let torus = synth::torus(2.0, 0.6, 60, 24);
    out.push(("torus", "torus".into(), torus.clone()));
    for seed in 1..=3u64 {
        out.push((
            "torus",
            format!("torus_jitter{seed}"),
            synth::jitter(&torus, 0.01 * seed as f64, seed),
        ));
    }
    out.push(("torus", "torus_fine".into(), synth::torus(2.0, 0.6, 80, 32)));
    out
}

pub fn run(a: DemoArgs) -> Result<ExitCode> {
    if a.hard {
        let root = a.out.join("hard");
        let (p, k, o, u) = (
            root.join("proportions"),
            root.join("kinds"),
            root.join("objects"),
            root.join("uneven"),
        );
        write_collection(&p, &proportions())?;
        write_collection(&k, &kinds())?;
        write_collection(&o, &objects())?;
        write_collection(&u, &uneven())?;
        outln!(
            "hard collections: {}, {}, {} and {}",
            p.display(),
            k.display(),
            o.display(),
            u.display()
        );
        outln!(
            "score every setting on them: wdd bench-retrieval {} {} {} {}",
            p.display(),
            k.display(),
            o.display(),
            u.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let mut cfg = a.stages.config()?;
    a.store.apply(&mut cfg.pipeline);
    let meshes = a.out.join("meshes");
    let shapes: Vec<(String, String, Mesh)> = collection()
        .into_iter()
        .map(|(c, n, m)| (c.to_string(), n, m))
        .collect();
    write_collection(&meshes, &shapes)?;
    // The main job: ingest the collection through the cached pipeline.
    let (inputs, _) = wdd::inputs::list(&meshes)?;
    let cache = a.store.open(&cfg)?;
    let jsonl = a.out.join("curves.jsonl");
    let mut out = std::io::BufWriter::new(std::fs::File::create(&jsonl)?);
    let mut records = Vec::new();
    let summary = pipeline::ingest(inputs, &cfg, &cache, &IngestOptions::default(), |r| {
        records.push(r.clone());
    });
    for r in &records {
        writeln!(out, "{}", serde_json::to_string(r)?)?;
    }
    out.flush()?;
    if let Some(f) = summary.failed.first() {
        anyhow::bail!("{} [{}]: {}", f.path, f.stage.name(), f.reason);
    }
    let labels: Vec<String> = records.iter().map(|r| r.path.clone()).collect();
    let class: Vec<String> = records
        .iter()
        .map(|r| r.class.clone().unwrap_or_default())
        .collect();
    let curves: Vec<Curve> = records
        .iter()
        .map(|r| {
            Curve::from_points(
                r.x.clone().unwrap_or_default(),
                r.f.clone().unwrap_or_default(),
                r.axis,
                r.mode.clone().unwrap_or_default(),
            )
        })
        .collect();
    let kind = cfg.curve.distance;
    // The default descriptor: the records' combination when they carry parts.
    let d = match cfg.collection.combination() {
        Some(c) => {
            let (labelled, _) = wdd::record::read_jsonl(&jsonl)?;
            super::matrix::combined(&labelled, &c)?
        }
        None => retrieval::matrix(labels.clone(), &curves, kind, cfg.curve.ground),
    };
    let csv = a.out.join("distances.csv");
    super::matrix::save(&d, &csv)?;
    super::matrix::save(&d, &a.out.join("distances.npy"))?;
    let e = retrieval::evaluate(&d, &class);
    let scores = a.out.join("scores.json");
    std::fs::write(&scores, serde_json::to_string_pretty(&e)? + "\n")?;
    let figs = figures(&a.out, &records, &class, &d, &e, cfg.curve.axis, kind)?;
    let computed = summary.stages.values().map(|c| c.computed).sum::<usize>();
    outln!(
        "demo: {} shapes in {} classes, {:.1}s ({} artifacts computed, cache {})",
        d.n(),
        e.classes.len(),
        summary.seconds,
        computed,
        cache.store().location()
    );
    super::eval::print_table(&e, &mut std::io::stdout().lock())?;
    outln!();
    outln!("meshes      {}", meshes.display());
    outln!("curves      {}", jsonl.display());
    outln!("distances   {} (and .npy)", csv.display());
    outln!("scores      {}", scores.display());
    for f in &figs {
        outln!("figure      {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The demo's three figures (curves, distance heat map, precision-recall); none without a
/// TrueType font.
#[cfg(feature = "plot")]
fn figures(
    out: &std::path::Path,
    records: &[wdd::pipeline::MeshRecord],
    class: &[String],
    d: &retrieval::DistanceMatrix,
    e: &retrieval::Evaluation,
    axis: wdd::curve::Axis,
    kind: wdd::curve::DistanceKind,
) -> Result<Vec<std::path::PathBuf>> {
    use wdd::plot;
    let series: Vec<plot::Series> = records
        .iter()
        .zip(class)
        .map(|(r, c)| plot::Series {
            class: c,
            x: r.x.as_deref().unwrap_or(&[]),
            y: r.f.as_deref().unwrap_or(&[]),
        })
        .collect();
    let figs = [
        out.join("curves.svg"),
        out.join("distances.svg"),
        out.join("pr.svg"),
    ];
    let xlabel = axis.label();
    let pr = [plot::Series {
        class: "wdd (this run)",
        x: &e.recall,
        y: &e.all.pr,
    }];
    // Figures need a TrueType font; without one the demo still delivers everything else.
    let drawn = plot::lines(
        &figs[0],
        "Demo: distribution curves by class",
        xlabel,
        "CDF",
        &series,
        Some((0.0, 1.0)),
    )
    .and_then(|_| {
        plot::heatmap(
            &figs[1],
            &format!("Demo: {} distances", kind.name()),
            d,
            class,
        )
    })
    .and_then(|_| {
        plot::lines(
            &figs[2],
            "Demo: precision-recall",
            "recall",
            "precision",
            &pr,
            Some((0.0, 1.02)),
        )
    });
    match drawn {
        Ok(()) => Ok(figs.to_vec()),
        Err(e @ plot::PlotError::NoFont) => {
            eprintln!("wdd: warning: figures skipped: {e}");
            Ok(Vec::new())
        }
        Err(e) => Err(e.into()),
    }
}

/// Without the `plot` feature the demo draws no figures.
#[cfg(not(feature = "plot"))]
fn figures(
    _: &std::path::Path,
    _: &[wdd::pipeline::MeshRecord],
    _: &[String],
    _: &retrieval::DistanceMatrix,
    _: &retrieval::Evaluation,
    _: wdd::curve::Axis,
    _: wdd::curve::DistanceKind,
) -> Result<Vec<std::path::PathBuf>> {
    Ok(Vec::new())
}
