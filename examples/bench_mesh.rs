//! Writes a benchmark mesh of `cargo bench --bench stages` as a file, for timing other tools
//! on the same surface: `cargo run --release --example bench_mesh -- torus:51200 torus.off`.

use wdd::mesh::{synth, write};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [spec, out] = args.as_slice() else {
        return Err(
            "usage: bench_mesh SPEC OUT (SPEC: torus:N or sphere:S; OUT: .off, .obj, .ply)".into(),
        );
    };
    let mesh = synth::benchmark_mesh(spec).ok_or_else(|| format!("unknown mesh {spec:?}"))?;
    write::save(&mesh, std::path::Path::new(out))?;
    eprintln!("{}: {} vertices", out, mesh.vertices.len());
    Ok(())
}
